"""Download YCB object meshes for users (``graspgrid fetch-ycb``).

The YCB Object and Model Set (Calli et al., CC BY 4.0) publishes per-object archives
``<name>_google_16k.tgz`` holding ``<name>/google_16k/textured.obj``: the 16k-face
meshes (metres) from which the YCB-Video models of the paper derive. They are
fetched into ``~/.cache/graspgrid/ycb`` (or ``--dest``), where ``ycb:<name>``
object references find them (:mod:`graspgrid.objects.catalog`).

The base URL can be overridden with ``$GRASPGRID_YCB_BASE_URL`` (a mirror, or a
local directory served over HTTP). Archives are extracted with tarfile's ``data``
filter (no absolute paths, no links out of the destination) into a temporary
directory and moved into place, so an interrupted download leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
import tarfile
import tempfile
import urllib.error
import urllib.request
from pathlib import Path

from graspgrid.errors import RetryableError, UnreadableMeshError
from graspgrid.objects.catalog import CACHE_YCB, YCB_VIDEO_OBJECTS

DEFAULT_BASE_URL = "http://ycb-benchmarks.s3-website-us-east-1.amazonaws.com/data/google"
MAX_ARCHIVE_BYTES = 200 * 1024 * 1024


def base_url() -> str:
    return os.environ.get("GRASPGRID_YCB_BASE_URL", DEFAULT_BASE_URL).rstrip("/")


def fetch_ycb(name: str, dest: Path = CACHE_YCB, *, timeout: float = 60.0) -> Path:
    """Download and unpack YCB object ``name`` under ``dest``; returns the mesh path.

    Idempotent: an object already present is not downloaded again.
    """
    if name not in YCB_VIDEO_OBJECTS and not name.replace("_", "").isalnum():
        raise UnreadableMeshError(f"not a YCB object name: {name!r}")
    final = dest / name / "google_16k" / "textured.obj"
    if final.is_file():
        return final
    url = f"{base_url()}/{name}_google_16k.tgz"
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest, prefix=".fetch-") as tmp:
        archive = Path(tmp) / "archive.tgz"
        try:
            with urllib.request.urlopen(url, timeout=timeout) as resp, open(archive, "wb") as fh:
                copied = 0
                while block := resp.read(1 << 20):
                    copied += len(block)
                    if copied > MAX_ARCHIVE_BYTES:
                        raise UnreadableMeshError(f"{url}: archive larger than {MAX_ARCHIVE_BYTES} bytes")
                    fh.write(block)
        except urllib.error.HTTPError as e:
            if 400 <= e.code < 500:
                raise UnreadableMeshError(f"{url}: HTTP {e.code} (unknown YCB object {name!r}?)") from e
            raise RetryableError(f"{url}: HTTP {e.code}") from e
        except (urllib.error.URLError, TimeoutError, ConnectionError) as e:
            raise RetryableError(f"cannot download {url}: {e}") from e
        unpack = Path(tmp) / "unpacked"
        try:
            with tarfile.open(archive, "r:gz") as tar:
                tar.extractall(unpack, filter="data")
        except (tarfile.TarError, OSError) as e:
            raise UnreadableMeshError(f"{url}: not a valid YCB archive ({e})") from e
        mesh = unpack / name / "google_16k" / "textured.obj"
        if not mesh.is_file():
            raise UnreadableMeshError(f"{url}: archive has no {name}/google_16k/textured.obj")
        target = dest / name
        if target.exists():
            shutil.rmtree(target)
        os.replace(unpack / name, target)
    return final
