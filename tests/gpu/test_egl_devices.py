"""The EGL device chosen for a process given a GPU: the one whose EGL_CUDA_DEVICE_NV is that CUDA
device, whatever EGL's order. The matching is tested on fake device lists; the query itself needs
an NVIDIA EGL driver (not on this project's machines), so here it only has to find no CUDA device."""

from __future__ import annotations

from app.gpu.egl_devices import (
    EGLDevice,
    assigned_cuda_ordinal,
    cuda_egl_device,
    match_cuda_device,
    query_devices,
)
from app.settings import GLSettings

NV = "EGL_NV_device_cuda EGL_EXT_device_drm"
MESA = "EGL_MESA_device_software"


def test_the_egl_device_is_matched_by_its_cuda_ordinal_not_its_position() -> None:
    # EGL lists the software device first and the GPUs in the driver's order, not CUDA's
    devices = [EGLDevice(0, MESA, None), EGLDevice(1, NV, 2), EGLDevice(2, NV, 0), EGLDevice(3, NV, 1)]
    assert match_cuda_device(devices, 0) == 2
    assert match_cuda_device(devices, 1) == 3
    assert match_cuda_device(devices, 2) == 1
    assert match_cuda_device(devices, 3) is None  # not a device here: EGL's default is used
    # a CUDA ordinal without the extension does not count (a driver that does not say it)
    assert match_cuda_device([EGLDevice(0, MESA, 0)], 0) is None
    assert match_cuda_device([], 0) is None


def test_the_assigned_gpu_is_cuda_ordinal_0_when_one_is_visible() -> None:
    assert assigned_cuda_ordinal({"CUDA_VISIBLE_DEVICES": "3"}) == 0  # Ray gave GPU 3: it is ordinal 0 here
    assert assigned_cuda_ordinal({"CUDA_VISIBLE_DEVICES": "GPU-5c1e,GPU-77aa"}) == 0
    assert assigned_cuda_ordinal({"CUDA_VISIBLE_DEVICES": ""}) is None  # Ray's actor with no GPU
    assert assigned_cuda_ordinal({"CUDA_VISIBLE_DEVICES": "-1"}) is None
    assert assigned_cuda_ordinal({}) is None


def test_on_mesa_no_device_claims_a_cuda_ordinal(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    libegl = GLSettings.from_env().libegl
    assert all(device.cuda_device is None for device in query_devices(libegl))
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "0")
    assert cuda_egl_device(libegl) is None  # so EGL's default device, as before
    assert query_devices("libEGL-that-does-not-exist.so.9") == []
