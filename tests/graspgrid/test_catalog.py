"""Object references and the YCB downloader, against a real HTTP server on loopback."""

from __future__ import annotations

import http.server
import io
import tarfile
import threading

import pytest
import trimesh

from graspgrid.errors import RetryableError, UnreadableMeshError
from graspgrid.objects.catalog import resolve_object, ycb_mesh_path
from graspgrid.objects.ycb import fetch_ycb


def _ycb_archive(name: str, mesh: trimesh.Trimesh, extra: dict[str, bytes] | None = None) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        files = {f"{name}/google_16k/textured.obj": mesh.export(file_type="obj").encode(), **(extra or {})}
        for path, data in files.items():
            info = tarfile.TarInfo(path)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


@pytest.fixture
def ycb_server(monkeypatch):
    """A real HTTP server on 127.0.0.1 serving YCB-style archives from a dict."""
    archives: dict[str, bytes] = {}

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            data = archives.get(self.path.rsplit("/", 1)[-1])
            if data is None:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *a):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    monkeypatch.setenv("GRASPGRID_YCB_BASE_URL", f"http://127.0.0.1:{server.server_address[1]}/data/google")
    yield archives
    server.shutdown()
    server.server_close()


def test_fetch_unpacks_and_resolves(ycb_server, tmp_path, monkeypatch):
    box = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    ycb_server["999_test_box_google_16k.tgz"] = _ycb_archive("999_test_box", box)
    path = fetch_ycb("999_test_box", tmp_path)
    assert path == tmp_path / "999_test_box" / "google_16k" / "textured.obj"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".fetch-")]  # temp dir cleaned up
    # idempotent: a second call does not download (the server no longer has it)
    ycb_server.clear()
    assert fetch_ycb("999_test_box", tmp_path) == path
    monkeypatch.setenv("GRASPGRID_YCB_DIR", str(tmp_path))
    assert ycb_mesh_path("999_test_box") == path
    obj = resolve_object("ycb:999_test_box")
    assert obj.name == "999_test_box" and obj.mass_properties.volume == pytest.approx(0.04 * 0.05 * 0.06, rel=1e-6)


def test_fetch_errors(ycb_server, tmp_path):
    with pytest.raises(UnreadableMeshError, match="HTTP 404"):
        fetch_ycb("000_missing", tmp_path)
    ycb_server["001_bad_google_16k.tgz"] = b"not a tarball"
    with pytest.raises(UnreadableMeshError, match="not a valid YCB archive"):
        fetch_ycb("001_bad", tmp_path)
    # an archive trying to write outside the destination is refused by the data filter
    evil = _ycb_archive("002_evil", trimesh.creation.box(), extra={"../../escape.txt": b"x"})
    ycb_server["002_evil_google_16k.tgz"] = evil
    with pytest.raises(UnreadableMeshError):
        fetch_ycb("002_evil", tmp_path)
    assert not (tmp_path.parent / "escape.txt").exists()
    assert not (tmp_path / "002_evil").exists()


def test_unreachable_mirror_is_retryable(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPGRID_YCB_BASE_URL", "http://127.0.0.1:9/nothing")  # discard port: refused
    with pytest.raises(RetryableError):
        fetch_ycb("025_mug", tmp_path, timeout=2)


def test_unknown_ycb_reference(monkeypatch, tmp_path):
    monkeypatch.setenv("GRASPGRID_YCB_DIR", str(tmp_path))
    with pytest.raises(UnreadableMeshError, match="fetch-ycb"):
        ycb_mesh_path("no_such_object_here")


def test_shared_ycb_dir_is_beside_the_project_root():
    # the project root holds pyproject.toml; the shared data folder sits beside it (../shared/data/ycb)
    from graspgrid.objects import catalog

    assert (catalog.PROJECT_ROOT / "pyproject.toml").is_file()
    assert catalog.PROJECT_ROOT.parent / "shared" / "data" / "ycb" == catalog.SHARED_YCB
