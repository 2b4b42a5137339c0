"""FSG inference service: FastAPI app (`create_app`) serving POST /grasp on onnxruntime."""

from .settings import Settings

__all__ = ["Settings", "create_app"]


def create_app(settings: Settings | None = None):
    """The ASGI app (uvicorn factory: `uvicorn --factory fsg_inference:create_app`)."""
    from .app import create_app as _create

    return _create(settings)
