# Development override of docker-compose.yml: no credentials. The router neither authenticates nor
# controls access, the parts connect without users, the service takes no API keys: whoever reaches
# 7447 or 8000 drives the arm. For a machine whose ports nobody else reaches (README "Security"):
#   docker compose -f docker-compose.yml -f deploy/docker-compose.dev.yml up --build
# It only swaps the secret files for those of deploy/dev/ (committed: they hold no secret).
# Checked by tests/deploy/test_container_files.py.
secrets:
  zenoh_router:
    file: ./deploy/dev/router.json5
  zenoh_credentials:
    file: ./deploy/dev/zenoh_credentials  # empty: the development router reads no dictionary
  zenoh_executor:
    file: ./deploy/dev/client.json5
  zenoh_inference:
    file: ./deploy/dev/client.json5
  zenoh_cell:
    file: ./deploy/dev/client.json5
  fsg_api_keys:
    file: ./deploy/dev/api_keys.json  # no key: every route open
