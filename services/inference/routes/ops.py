"""Operations routes: GET /healthz (liveness), /readyz (models loaded and warm; Zenoh connected when
execute is enabled; error messages only for a caller with a key where keys are set), /metrics
(Prometheus; scope `metrics`), /v1/models (the served models' cards)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response

from ..deps import StateDep

router = APIRouter()


@router.get("/healthz", summary="liveness")
async def healthz():
    return {"status": "ok"}


@router.get("/readyz", summary="readiness: models loaded and warm; Zenoh connected when execute is enabled",
            responses={503: {"description": "not ready"}})
async def readyz(request: Request, state: StateDep):
    # internal error messages only for a caller with a valid key (or where no keys are set)
    detail = not state.auth.enabled or state.auth.principal(dict(request.scope.get("headers") or [])) is not None
    r = state.readiness(detail)
    state.metrics.models_ready.set(1 if state.registry.ready else 0)
    return JSONResponse(r, status_code=200 if r["ready"] else 503)


@router.get("/metrics", summary="Prometheus metrics")
async def metrics(state: StateDep):
    data, ctype = state.metrics.render()
    return Response(data, media_type=ctype)


@router.get("/v1/models", summary="model cards of the served models")
async def models(state: StateDep):
    return {"models": [{**m.card.raw, "name": m.card.name, "version": m.card.version,
                        "sha256": m.card.sha256, "warm": m.warm, "provider": m.provider,
                        "precision": m.precision} for m in state.registry.models.values()],
            "errors": state.registry.errors}
