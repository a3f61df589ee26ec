# openapi-python-client's config for Facet (docs/clients.md):
#   openapi-python-client generate --url http://127.0.0.1:8000/openapi.json \
#       --config clients/openapi-python-client.yaml --output-path facet-client
# The generator reads only the media types it knows; the images are binary files to it.
project_name_override: facet-client
package_name_override: facet_client
content_type_overrides:
  image/png: application/octet-stream
  image/webp: application/octet-stream
  image/avif: application/octet-stream
  image/jpeg: application/octet-stream
  "text/plain; version=1.0.0; charset=utf-8": text/plain
post_hooks: []
