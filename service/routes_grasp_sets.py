"""``/v1/grasp-sets``: upload a grasp set (any format of :mod:`graspgrid.io.grasp_formats`), get one, list them.

An upload is the file's bytes (raw body, ``?format=&name=&gripper=``) or a multipart form (``file``, and
optionally the same fields plus ``camera_to_object``: a (4,4) ``.npy`` or 16 numbers as JSON). Its size is
bounded by ``GRASPGRID_MAX_GRASP_SET_BYTES`` (413, from Content-Length before reading, and while reading)
and its grasp count by ``GRASPGRID_MAX_GRASP_SET_GRASPS`` (422, from the file's header before its rows
are parsed). The format's frame is converted to the ACRONYM hand frame of ``gripper`` (default the
default gripper; it must be the gripper of the reference the set will be scored against), and the set
is stored under its id (:mod:`graspgrid.io.grasp_set_store`): 201, or 200 with the same id when it was
stored before. A bad file is 422 naming the field and the row, and nothing is stored.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import AsyncGenerator
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, HTTPException, Path, Query, Request, Response
from fastapi.responses import JSONResponse
from pydantic import Field
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.grippers.resolver import gripper_ref_hash
from graspgrid.io.grasp_formats import FORMATS, read_grasp_set
from graspgrid.io.grasp_set_store import grasp_set_meta, list_grasp_sets, put_grasp_set

from .deps import Authorized, CpuSlotsDep, GrippersDep, SettingsDep, StoreDep
from .models import GRIPPER_REF, Strict

router = APIRouter(prefix="/v1/grasp-sets", tags=["grasp sets"], dependencies=[Authorized])
GraspSetId = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="grasp set id (16 hex digits)")]
FIELDS = ("file", "format", "name", "gripper", "camera_to_object")


class GraspSetInfo(Strict):
    id: str = Field(description="content address: sha256 of the poses, scores and gripper (16 hex digits)")
    name: str
    format: str = Field(description="the format the file was read as")
    grasps: int
    has_scores: bool
    gripper: str = Field(description="the gripper whose ACRONYM hand frame the poses were converted to")
    gripper_hash: str
    content_hash: str
    bytes: int = Field(description="size of the stored poses file")
    created_at: float = Field(description="unix time [s]")


class GraspSetList(Strict):
    grasp_sets: list[GraspSetInfo]
    total: int
    limit: int
    offset: int


_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": f"the grasp file's bytes (formats: {', '.join(FORMATS)}), or multipart/form-data with `file` "
        "and optionally `format`, `name`, `gripper`, `camera_to_object` ((4,4) .npy, or 16 numbers as JSON)",
        "content": {
            "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "format": {"type": "string", "enum": list(FORMATS)},
                        "name": {"type": "string", "maxLength": 128},
                        "gripper": {"type": "string", "pattern": GRIPPER_REF},
                        "camera_to_object": {"type": "string", "format": "binary"},
                    },
                }
            },
        },
    }
}


def too_large(limit: int) -> HTTPException:
    return HTTPException(
        413,
        f"grasp set upload larger than {limit} bytes, this service's limit (GRASPGRID_MAX_GRASP_SET_BYTES): send "
        "fewer grasps, or ask the operator to raise GRASPGRID_MAX_GRASP_SET_BYTES",
    )


async def _limited(request: Request, limit: int) -> AsyncGenerator[bytes, None]:
    seen = 0
    async for chunk in request.stream():
        seen += len(chunk)
        if seen > limit:
            raise too_large(limit)
        yield chunk


async def _read_upload(request: Request, limit: int) -> tuple[bytes, dict[str, Any]]:
    """(file bytes, form fields) of a raw or multipart upload, refused past ``limit`` bytes."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise too_large(limit)
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        return b"".join([c async for c in _limited(request, limit)]), {}
    try:
        form = await MultiPartParser(request.headers, _limited(request, limit), max_files=2, max_fields=8).parse()
    except MultiPartException as e:
        raise GraspSetError(f"multipart upload: {e.message}", field="file") from None
    try:
        unknown = sorted(set(form.keys()) - set(FIELDS))
        if unknown:
            raise GraspSetError(f"unknown form fields {unknown}: send {list(FIELDS)}", field="file")
        files = form.getlist("file")
        if len(files) != 1 or not isinstance(files[0], UploadFile):
            raise GraspSetError("send exactly one grasp file as the form field `file`", field="file")
        fields: dict[str, Any] = {}
        for k in ("format", "name", "gripper", "camera_to_object"):
            v = form.get(k)
            if isinstance(v, UploadFile):
                v = await v.read()
            if v is not None:
                fields[k] = v
        return await files[0].read(), fields
    finally:
        await form.close()


def _camera(v) -> np.ndarray | None:
    """camera_to_object from a form field: a (4,4) .npy file, or 16 numbers as JSON (nested or flat)."""
    if v is None:
        return None
    try:
        if isinstance(v, bytes) and v.startswith(b"\x93NUMPY"):
            a = np.load(io.BytesIO(v), allow_pickle=False)
        else:
            a = np.asarray(json.loads(v), np.float64)
        return np.asarray(a, np.float64).reshape(4, 4)
    except (ValueError, TypeError, OSError) as e:
        raise GraspSetError(f"a (4,4) matrix as .npy or 16 numbers as JSON, got something else ({e})", field="camera_to_object") from None


def _parse_and_store(store, grippers, data: bytes, fmt, name: str, gripper: str, camera, max_grasps: int) -> tuple[dict, bool]:
    """Read, validate and convert the file, store the set (CPU-heavy: on a worker thread)."""
    desc = grippers.resolve(gripper)  # SpecError (422) naming the known grippers
    try:
        gs = read_grasp_set(data, fmt, gripper=desc, camera_to_object=camera, max_grasps=max_grasps, name=name)
    except GraspSetError:
        raise
    except (ValueError, KeyError, TypeError, OSError, EOFError, zipfile.BadZipFile) as e:  # a reader's parser gave up
        raise GraspSetError(f"unreadable {fmt or 'grasp'} file ({type(e).__name__}: {e})", field="file") from None
    return put_grasp_set(store, gs, gripper=gripper, gripper_hash=gripper_ref_hash(gripper, desc.content_hash()))


def _error(e: GraspSetError) -> JSONResponse:
    return JSONResponse({"detail": f"GraspSetError: {e}", "field": e.field, "row": e.row}, status_code=422)


@router.post(
    "",
    status_code=201,
    response_model=GraspSetInfo,
    openapi_extra=_UPLOAD_BODY,
    responses={
        200: {"description": "this set was stored before: the same id, nothing stored again"},
        413: {"description": "upload over GRASPGRID_MAX_GRASP_SET_BYTES"},
        422: {"description": "not a usable grasp file: `field` and `row` name the fault; more grasps than GRASPGRID_MAX_GRASP_SET_GRASPS"},
        429: {"description": "every CPU slot stayed busy (see Retry-After)"},
    },
)
async def upload_grasp_set(
    request: Request,
    response: Response,
    store: StoreDep,
    grippers: GrippersDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    format: Annotated[str | None, Query(description=f"one of {', '.join(FORMATS)}; default: detected from the bytes")] = None,
    name: Annotated[str | None, Query(max_length=128, description="a display name")] = None,
    gripper: Annotated[
        str | None, Query(pattern=GRIPPER_REF, description="the gripper of the reference the set is for (default the default gripper)")
    ] = None,
) -> Any:
    """Upload a grasp set; validated, converted to the gripper's ACRONYM hand frame, stored under its id."""
    try:
        data, form = await _read_upload(request, settings.max_grasp_set_bytes)
        fmt = form.get("format", format)
        if isinstance(fmt, bytes) or (fmt is not None and fmt not in FORMATS):
            raise GraspSetError(f"unknown format {fmt!r}; formats: {', '.join(FORMATS)}", field="format")
        if not data:
            raise GraspSetError("the upload is empty: send the grasp file's bytes", field="file")
        label = form.get("name", name) or ""
        grip = form.get("gripper", gripper) or DEFAULT_GRIPPER
        if not isinstance(label, str) or len(label) > 128 or not isinstance(grip, str) or len(grip) > 64:
            raise GraspSetError("name (at most 128 characters) and gripper (a name or id) must be short texts", field="name")
        camera = _camera(form.get("camera_to_object"))
        meta, created = await cpu.run(_parse_and_store, store, grippers, data, fmt, label, grip, camera, settings.max_grasp_set_grasps)
    except GraspSetError as e:
        return _error(e)
    if not created:
        response.status_code = 200
    return GraspSetInfo(**meta)


@router.get("", response_model=GraspSetList)
def list_sets(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> GraspSetList:
    """A page of the stored grasp sets, newest first."""
    metas, total = list_grasp_sets(store, limit=limit, offset=offset)
    return GraspSetList(grasp_sets=[GraspSetInfo(**m) for m in metas], total=total, limit=limit, offset=offset)


@router.get("/{grasp_set_id}", response_model=GraspSetInfo, responses={404: {"description": "unknown grasp set"}})
def get_set(grasp_set_id: GraspSetId, store: StoreDep) -> GraspSetInfo:
    meta = grasp_set_meta(store, grasp_set_id)
    if meta is None:
        raise HTTPException(404, f"unknown grasp set {grasp_set_id!r}")
    return GraspSetInfo(**meta)
