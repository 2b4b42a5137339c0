"""The service's routes, one file each: grasp.py (POST /grasp, /v1/grasp), ops.py (health,
readiness, metrics, model cards)."""
