"""Which EGL device is the CUDA device this process was given (a Ray actor with ``num_gpus``, a
container with one GPU): matched through ``EGL_NV_device_cuda`` (``eglQueryDeviceAttribEXT(dev,
EGL_CUDA_DEVICE_NV)`` is the device's CUDA ordinal in this process), never by assuming that EGL
enumerates devices in CUDA's order (it does not: Mesa's software device and the NVIDIA devices
come in the driver's order, and ``CUDA_VISIBLE_DEVICES`` renumbers CUDA's side only).

Ray sets ``CUDA_VISIBLE_DEVICES`` to the GPU it assigned, so that GPU is CUDA ordinal 0 here. The
matching is a pure function of the device list (unit-tested with a fake list); the query itself
needs an NVIDIA EGL driver, which this project's CI machines do not have."""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence
from dataclasses import dataclass

EGL_EXTENSIONS = 0x3055
EGL_CUDA_DEVICE_NV = 0x323A
CUDA_EXTENSION = "EGL_NV_device_cuda"
MAX_DEVICES = 32


@dataclass(frozen=True)
class EGLDevice:
    """One device of ``eglQueryDevicesEXT``: its position there (moderngl's ``device_index``),
    its extension string, and its CUDA ordinal when it has ``EGL_NV_device_cuda``."""

    index: int
    extensions: str
    cuda_device: int | None


def assigned_cuda_ordinal(environ: dict[str, str] | None = None) -> int | None:
    """0 when ``CUDA_VISIBLE_DEVICES`` names a GPU (the first visible one is the one assigned),
    None when it is unset or empty (no GPU given: the default EGL device)."""
    visible = (os.environ if environ is None else environ).get("CUDA_VISIBLE_DEVICES", "").strip()
    return 0 if visible and visible != "-1" else None


def match_cuda_device(devices: Sequence[EGLDevice], cuda_ordinal: int) -> int | None:
    """The EGL index of the device that is CUDA device ``cuda_ordinal`` (None: no such device)."""
    for device in devices:
        if CUDA_EXTENSION in device.extensions.split() and device.cuda_device == cuda_ordinal:
            return device.index
    return None


def _entry(lib: ctypes.CDLL, name: bytes, restype: object, argtypes: list[object]) -> object | None:
    get = lib.eglGetProcAddress
    get.restype, get.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
    address = get(name)
    return ctypes.CFUNCTYPE(restype, *argtypes)(address) if address else None  # type: ignore[arg-type]


def query_devices(libegl: str) -> list[EGLDevice]:
    """The EGL devices with their extensions and CUDA ordinals ([] without EGL_EXT_device_query)."""
    try:
        lib = ctypes.CDLL(libegl)
    except OSError:
        return []
    query = _entry(lib, b"eglQueryDevicesEXT", ctypes.c_uint,
                   [ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)])
    describe = _entry(lib, b"eglQueryDeviceStringEXT", ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_int])
    attribute = _entry(lib, b"eglQueryDeviceAttribEXT", ctypes.c_uint,
                       [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_ssize_t)])
    if query is None or describe is None or attribute is None:
        return []
    handles = (ctypes.c_void_p * MAX_DEVICES)()
    count = ctypes.c_int(0)
    if not query(MAX_DEVICES, handles, ctypes.byref(count)):  # type: ignore[operator]
        return []
    devices = []
    for index in range(count.value):
        extensions = (describe(handles[index], EGL_EXTENSIONS) or b"").decode(errors="replace")  # type: ignore[operator]
        value = ctypes.c_ssize_t(-1)
        cuda = None
        if CUDA_EXTENSION in extensions.split() and attribute(  # type: ignore[operator]
                handles[index], EGL_CUDA_DEVICE_NV, ctypes.byref(value)):
            cuda = int(value.value)
        devices.append(EGLDevice(index, extensions, cuda))
    return devices


def cuda_egl_device(libegl: str) -> int | None:
    """The EGL device index of the CUDA device this process was given, or None (no GPU given,
    or no EGL device says it is that CUDA device: then EGL's default device is used)."""
    ordinal = assigned_cuda_ordinal()
    if ordinal is None:
        return None
    return match_cuda_device(query_devices(libegl), ordinal)
