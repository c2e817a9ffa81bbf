"""The head's autonomy (docs/autonomy.md): a goal clicked on the page's map, exploration,
stop (writes: origin and token checked, each one action of :mod:`console.schema.actions`),
and the map the page draws and the operator clicks on (read: same origin, like the state).

The autonomy only drives while the operator in control holds its enable (the ``auto`` flag
of the teleop heartbeat, docs/design.md §10.4), so setting a goal moves nothing by itself.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict

from console.schema.actions import AutonomyStopAction, Coordinate, ExploreAction, GoalAction

from ..auth import origin_ok
from ..console import ConsoleDep, WriterDep

router = APIRouter(prefix="/api")


class GoalBody(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    x: Coordinate
    y: Coordinate


@router.post("/goal")
async def api_goal(body: GoalBody, c: WriterDep):
    """A goal (x, y) in the map frame (m) for the head's planner."""
    return await c.post(GoalAction(x=body.x, y=body.y))


@router.post("/explore")
async def api_explore(c: WriterDep):
    """Explore until no frontier is reachable."""
    return await c.post(ExploreAction())


@router.post("/autonomy/stop")
async def api_autonomy_stop(c: WriterDep):
    return await c.post(AutonomyStopAction())


@router.get("/map")
async def api_map(request: Request, c: ConsoleDep):
    """The SLAM map as /snake/map sends it (PNG of the known cells, origin, resolution,
    version); 404 while there is none."""
    if not origin_ok(request):
        raise HTTPException(status_code=403, detail="cross-origin request refused")
    msg = await c.map_message()
    if msg is None:
        raise HTTPException(status_code=404, detail="no map yet")
    return JSONResponse(msg, headers={"cache-control": "no-store"})
