# The cell with Zenoh user/password authentication and access control (deploy/zenoh/router.json5)
# and the service's API keys from a secret file, over docker-compose.yml (README "Security"):
#   fsg security init deploy/secrets && cp deploy/secrets/.env .env
#   sudo chown 10001 deploy/secrets/zenoh_*.json5 deploy/secrets/api_keys.json   # the image's user fsg
#   docker compose -f docker-compose.yml -f deploy/docker-compose.secure.yml up --build
# (paths are relative to docker-compose.yml, the first file). Checked by tests/deploy/test_container_files.py.
services:
  zenoh:
    command: ["-c", "/run/secrets/zenoh_router", "--rest-http-port", "none"]
    secrets: [zenoh_router, zenoh_credentials]

  executor:
    environment:
      FSG_EXECUTOR_ZENOH__CONFIG: /run/secrets/zenoh_executor
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_executor  # for its healthcheck, `fsg executor state`
    secrets: [zenoh_executor]

  inference:
    environment:
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_inference
      FSG_API_KEYS_FILE: /run/secrets/fsg_api_keys
    secrets: [zenoh_inference, fsg_api_keys]

  demo:
    environment:
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_cell  # the demo is cell software (captures, resets, follows)
    secrets: [zenoh_cell]

secrets:
  zenoh_router:
    file: ./deploy/secrets/router.json5
  zenoh_credentials:
    file: ./deploy/secrets/zenoh_credentials
  zenoh_executor:
    file: ./deploy/secrets/zenoh_executor.json5
  zenoh_inference:
    file: ./deploy/secrets/zenoh_inference.json5
  zenoh_cell:
    file: ./deploy/secrets/zenoh_cell.json5
  fsg_api_keys:
    file: ./deploy/secrets/api_keys.json
