"""The handlers' dependencies (FastAPI `Depends`): the app instance's `ServiceState`."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .state import ServiceState


async def get_state(request: Request) -> ServiceState:
    """The state of the app serving `request` (set by fsg_inference.app.create_app). A coroutine:
    FastAPI runs a plain function dependency in its thread pool, a hop per request."""
    return request.app.state.fsg


StateDep = Annotated[ServiceState, Depends(get_state)]
