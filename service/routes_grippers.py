"""``/v1/grippers``: upload a gripper file (with its meshes), list the built-in and uploaded grippers, get one.

An upload is validated by the upload gate (:func:`graspgrid.simulation.linkage.load_uploaded_gripper`: the
gripper file loader, then a linkage MJCF must load in MuJoCo) and
stored in the results store under its content hash (``grippers/<id>.json``, the normalized description
with every part's hull inline), where workers on any node load it by id. Uploading the same gripper
again stores nothing new and answers 200 with the same id.
"""

from __future__ import annotations

from collections.abc import AsyncGenerator
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Request, Response
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser

from graspgrid.errors import SpecError
from graspgrid.grippers.builtins import GRIPPER_ID, builtin_gripper, builtin_names, is_builtin
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription
from graspgrid.grippers.stored import gripper_summary
from graspgrid.simulation.linkage import load_uploaded_gripper

from .deps import Authorized, CpuSlotsDep, GrippersDep, SettingsDep, StoreDep
from .models import GripperInfo, GripperList

router = APIRouter(prefix="/v1/grippers", tags=["grippers"], dependencies=[Authorized])
GripperRef = Annotated[str, Path(max_length=64, description="a built-in's name or an uploaded gripper's id")]
MAX_MESHES = 64  # a gripper file has at most 64 parts

_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": "multipart/form-data: `file` = the gripper file (YAML, format graspgrid-gripper/1), plus one "
        "`meshes` file per mesh a part names (file name = the part's `mesh:` path, or its last component); "
        "or a self-contained gripper file (boxes or inline vertices) as the raw body (application/yaml)",
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "meshes": {"type": "array", "items": {"type": "string", "format": "binary"}},
                    },
                }
            },
            "application/yaml": {"schema": {"type": "string", "format": "binary"}},
        },
    }
}


class GripperTooLarge(HTTPException):
    def __init__(self, limit: int):
        super().__init__(
            413,
            f"gripper upload larger than {limit} bytes, this service's limit (GRASPGRID_MAX_GRIPPER_BYTES): "
            "send fewer or smaller meshes, or ask the operator to raise GRASPGRID_MAX_GRIPPER_BYTES",
        )


def info(gid: str, desc: GripperDescription, source: str) -> GripperInfo:
    return GripperInfo(id=gid, source=source, default=gid == DEFAULT_GRIPPER, **gripper_summary(desc))  # type: ignore[arg-type]


async def _limited(request: Request, limit: int) -> AsyncGenerator[bytes, None]:
    """The request body, refused (413) as soon as it passes ``limit`` bytes."""
    seen = 0
    async for chunk in request.stream():
        seen += len(chunk)
        if seen > limit:
            raise GripperTooLarge(limit)
        yield chunk


async def _read_upload(request: Request, limit: int) -> tuple[bytes, dict[str, bytes]]:
    """(gripper file bytes, {mesh file name: bytes}) of a multipart or raw-YAML upload."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise GripperTooLarge(limit)  # fail fast, before reading
    ctype = request.headers.get("content-type", "")
    if not ctype.startswith("multipart/form-data"):
        body = b"".join([c async for c in _limited(request, limit)])
        if not body:
            raise SpecError("the request body is empty: send the gripper file (YAML), or a multipart form with `file`")
        return body, {}
    try:
        form = await MultiPartParser(request.headers, _limited(request, limit), max_files=1 + MAX_MESHES, max_fields=4).parse()
    except MultiPartException as e:
        raise SpecError(f"multipart upload: {e.message}") from None
    try:
        files = form.getlist("file")
        if len(files) != 1 or not isinstance(files[0], UploadFile):
            raise SpecError("file: send exactly one gripper file as the form field `file`")
        meshes: dict[str, bytes] = {}
        for m in form.getlist("meshes"):
            if not isinstance(m, UploadFile) or not m.filename or len(m.filename) > 256:
                raise SpecError("meshes: every `meshes` field must be a file with a name (at most 256 characters)")
            if m.filename in meshes:
                raise SpecError(f"meshes: {m.filename!r} was sent twice")
            meshes[m.filename] = await m.read()
        unknown = sorted(set(form.keys()) - {"file", "meshes"})
        if unknown:
            raise SpecError(f"unknown form fields {unknown}: send `file` and `meshes`")
        return await files[0].read(), meshes
    finally:
        await form.close()


def _validate_and_store(store, text: bytes, meshes: dict[str, bytes]) -> tuple[GripperInfo, bool]:
    """Validate the upload, store its normalized description under its content hash (CPU-heavy: a worker thread)."""
    desc = load_uploaded_gripper(text, meshes)
    gid, created = store.put_gripper(desc)
    return info(gid, desc, "uploaded"), created


@router.post(
    "",
    status_code=201,
    response_model=GripperInfo,
    openapi_extra=_UPLOAD_BODY,
    responses={
        200: {"description": "this gripper was uploaded before: the same id, nothing stored again"},
        413: {"description": "upload over GRASPGRID_MAX_GRIPPER_BYTES"},
        422: {"description": "not a valid gripper file, or a mesh missing or not convex (the field named)"},
        429: {"description": "every CPU slot stayed busy (see Retry-After)"},
    },
)
async def upload_gripper(request: Request, response: Response, store: StoreDep, settings: SettingsDep, cpu: CpuSlotsDep) -> GripperInfo:
    """Upload a gripper file and its meshes; validated, stored under its content-hash id (201; 200 if already stored).

    Use the returned `id` as a job's `grid.gripper` (or an evaluation's `gripper`).
    """
    text, meshes = await _read_upload(request, settings.max_gripper_bytes)
    if len(text) + sum(len(m) for m in meshes.values()) > settings.max_gripper_bytes:
        raise GripperTooLarge(settings.max_gripper_bytes)
    result, created = await cpu.run(_validate_and_store, store, text, meshes)
    if not created:
        response.status_code = 200
    return result


@router.get("", response_model=GripperList)
def list_grippers(
    store: StoreDep,
    grippers: GrippersDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> GripperList:
    """The built-in grippers (by name), then the uploaded ones (by id, sorted)."""
    uploaded = store.list_gripper_ids()
    refs = [(n, "builtin") for n in builtin_names()] + [(g, "uploaded") for g in uploaded]
    page = refs[offset : offset + limit]
    return GripperList(grippers=[info(ref, grippers.resolve(ref), source) for ref, source in page], limit=limit, offset=offset)


@router.get("/{gripper_id}", response_model=GripperInfo, responses={404: {"description": "unknown gripper"}})
def get_gripper_info(gripper_id: GripperRef, store: StoreDep) -> GripperInfo:
    """One gripper: a built-in by name, an uploaded one by id."""
    if is_builtin(gripper_id):
        return info(gripper_id, builtin_gripper(gripper_id), "builtin")
    desc = store.load_gripper(gripper_id) if GRIPPER_ID.match(gripper_id) else None
    if desc is None:
        raise HTTPException(404, f"unknown gripper {gripper_id!r}: a built-in's name ({builtin_names()}) or an uploaded gripper's id")
    return info(gripper_id, desc, "uploaded")
