"""motionopt.viewer: the HTML page is drawn by a real (headless) Chromium, and the live
server listens on 127.0.0.1 only.

Chromium is required: without it these tests fail (CI installs it).
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from motionopt.exceptions import MotionoptError
from motionopt.robot import load_robot
from motionopt.viewer import LiveViewer, Poses, frame_swept_volume, write_html
from motionopt.viewer.kinematics import FOV_Y

ROOT = Path(__file__).resolve().parents[1]
ARM_URDF = ROOT / "robots" / "two_link_planar.urdf"


# --------------------------------------------------------------------------- helpers


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        exe = shutil.which(name)
        if exe:
            return exe
    pytest.fail(
        "Chromium is needed to test the HTML viewer and was not found on PATH: install it "
        "(Debian/Ubuntu: `apt-get install -y chromium`)",
        pytrace=False,
    )


def _chromium_args(tmp_path: Path, budget_ms: int) -> list[str]:
    profile = tmp_path / f"profile-{budget_ms}-{time.monotonic_ns()}"
    return [
        _chromium(),
        "--headless=new",
        "--no-sandbox",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={profile}",
        "--window-size=800,600",
        f"--virtual-time-budget={budget_ms}",
    ]


def _screenshot(page: Path, tmp_path: Path, budget_ms: int) -> np.ndarray:
    """``(H, W, 3)`` int RGB screenshot of ``page`` after ``budget_ms`` of virtual time."""
    from PIL import Image

    out = tmp_path / f"{page.stem}-{budget_ms}.png"
    cmd = [*_chromium_args(tmp_path, budget_ms), f"--screenshot={out}", page.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, timeout=90)
    assert out.exists(), f"chromium made no screenshot (exit {proc.returncode}): {proc.stderr.decode()[-800:]}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=int)


def _dump_dom(page: Path, tmp_path: Path, budget_ms: int) -> str:
    cmd = [*_chromium_args(tmp_path, budget_ms), "--dump-dom", page.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, timeout=90).stdout.decode("utf-8", "replace")


def _foreground(img: np.ndarray) -> np.ndarray:
    """Pixels unlike their row's background (the page is a vertical gradient), outside the
    time overlay (top left) and meshcat's controls button (top right)."""
    background = np.median(img, axis=1, keepdims=True)
    mask = np.abs(img - background).sum(axis=2) > 60
    mask[:50, :420] = False
    mask[:30, -260:] = False
    return mask


def _colour(img: np.ndarray, kind: str) -> np.ndarray:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    if kind == "orange":  # link 2 of the arm (0.9, 0.5, 0.1), shaded
        return (r > 120) & (r - b > 80) & (g > 50) & (g < r)
    if kind == "blue":  # link 1 of the arm (0.2, 0.4, 0.8), shaded
        return (b > 110) & (b - r > 60)
    raise ValueError(kind)


def _moved_pixels(a: np.ndarray, b: np.ndarray) -> int:
    """How many robot pixels differ between two screenshots (overlay and controls excluded)."""
    region = _foreground(a) | _foreground(b)
    return int(((np.abs(a - b).sum(axis=2) > 60) & region).sum())


def _assert_animates(page: Path, tmp_path: Path, budgets: tuple[int, ...], min_moved: int) -> list[np.ndarray]:
    """Screenshots at the given virtual times; at least two of them differ in the robot region.

    The budgets are half a period apart; a third is only taken if the first two happen to
    show the same pose (headless virtual time is not exact).
    """
    shots = [_screenshot(page, tmp_path, budgets[0]), _screenshot(page, tmp_path, budgets[1])]
    moved = _moved_pixels(shots[0], shots[1])
    if moved < min_moved and len(budgets) > 2:
        shots.append(_screenshot(page, tmp_path, budgets[2]))
        moved = max(moved, _moved_pixels(shots[0], shots[2]), _moved_pixels(shots[1], shots[2]))
    assert moved >= min_moved, f"the robot did not move between screenshots ({moved} pixels changed)"
    return shots


def _ramp(t: np.ndarray, tf: float) -> np.ndarray:
    return (1 - np.cos(np.pi * np.clip(t / tf, 0, 1))) / 2


@pytest.fixture(scope="module")
def arm():
    return load_robot(ARM_URDF)


def _arm_motion(tf: float = 1.0):
    t = np.linspace(0.0, tf, 31)
    s = t / tf
    q = np.stack([np.pi / 2 * (1 - s), np.zeros_like(s)], axis=1)  # hanging down → horizontal
    return t, q


# --------------------------------------------------------------------------- HTML pages


def test_arm_page_draws_and_animates_in_chromium(arm, tmp_path):
    t, q = _arm_motion(1.0)
    page = write_html(arm, t, q, tmp_path / "arm.html")
    assert page == tmp_path / "arm.html"
    text = page.read_text()
    assert "<title>two_link_planar — motion 0.00 … 1.00 s (motionopt)</title>" in text
    assert 'id="motionopt-clock"' in text and "viewer.animator" in text
    assert 'src="main.min.js"' not in text and "127.0.0.1" not in text  # self-contained
    assert [p.name for p in tmp_path.iterdir()] == ["arm.html"]  # no temp file left

    shots = _assert_animates(page, tmp_path, (200, 700, 450), min_moved=1500)
    for img in shots:
        fg = _foreground(img)
        assert fg.sum() > 4000, "the page shows (almost) nothing but the background"
        assert (_colour(img, "orange") & fg).sum() > 500, "link 2 (orange) is not drawn"
        assert (_colour(img, "blue") & fg).sum() > 500, "link 1 (blue) is not drawn"
        # framed: the robot spans a good part of the view, not a speck in a corner
        rows, cols = np.nonzero(fg)
        assert rows.max() - rows.min() > 0.3 * img.shape[0]
        assert cols.max() - cols.min() > 0.15 * img.shape[1]


def test_arm_page_shows_the_running_time(arm, tmp_path):
    t, q = _arm_motion(1.0)
    page = write_html(arm, t + 2.0, q, tmp_path / "clock.html", loop=True)  # times 2 … 3 s
    dom = _dump_dom(page, tmp_path, 600)
    m = re.search(r'id="motionopt-clock"[^>]*>two_link_planar: t = ([0-9.]+) s / 3\.00 s', dom)
    assert m, "the clock overlay was not updated by its script"
    assert 2.0 <= float(m.group(1)) <= 3.0


def test_ur5_page_draws_meshes_and_animates_in_chromium(tmp_path):
    ur5 = load_robot("ur5")
    assert ur5.visual_model is not None and ur5.visual_model.ngeoms > 0
    t = np.linspace(0.0, 2.0, 41)
    s = _ramp(t, 2.0)[:, None]
    q = (1 - s) * ur5.neutral() + s * np.array([1.0, -1.2, 1.5, -0.8, 1.2, 0.5])
    page = write_html(ur5, t, q, tmp_path / "ur5.html")
    assert page.stat().st_size > 1_000_000  # the meshes are embedded
    shots = _assert_animates(page, tmp_path, (300, 1300, 800), min_moved=2000)
    for img in shots:
        fg = _foreground(img)
        assert fg.sum() > 10000, "the UR5 meshes are not drawn"
        rows, cols = np.nonzero(fg)
        assert rows.max() - rows.min() > 0.25 * img.shape[0]
        assert cols.max() - cols.min() > 0.25 * img.shape[1]


def test_robot_without_visuals_is_drawn_as_a_stick_figure(arm, tmp_path):
    bare = dataclasses.replace(arm, visual_model=None)
    t, q = _arm_motion(1.0)
    with pytest.warns(UserWarning, match="no visual geometry"):
        page = write_html(bare, t, q, tmp_path / "bare.html", loop=False)
    img = _screenshot(page, tmp_path, 300)
    fg = _foreground(img)
    assert (_colour(img, "orange") & fg).sum() > 300  # the stick figure's links


def test_single_pose_and_bad_input(arm, tmp_path):
    page = write_html(arm, [0.0], [[0.3, 0.2]], tmp_path / "pose.html")
    assert "two_link_planar" in page.read_text()
    with pytest.raises(MotionoptError, match="shape"):
        write_html(arm, [0.0, 1.0], np.zeros((2, 3)), tmp_path / "x.html")
    with pytest.raises(MotionoptError, match="increasing"):
        write_html(arm, [0.0, 0.0], np.zeros((2, 2)), tmp_path / "x.html")
    with pytest.raises(MotionoptError, match="finite"):
        write_html(arm, [0.0, np.nan], np.zeros((2, 2)), tmp_path / "x.html")
    with pytest.raises(MotionoptError, match="fps"):
        write_html(arm, [0.0, 1.0], np.zeros((2, 2)), tmp_path / "x.html", fps=0)
    assert not (tmp_path / "x.html").exists()
    with pytest.raises(MotionoptError, match="cannot write"):
        write_html(arm, [0.0, 1.0], np.zeros((2, 2)), tmp_path / "no" / "such" / "dir.html")


# --------------------------------------------------------------------------- live server


def _listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket of process ``pid`` in LISTEN state (Linux /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with_target = os.readlink(fd) if fd.is_symlink() else ""
        m = re.fullmatch(r"socket:\[(\d+)\]", with_target)
        if m:
            inodes.add(m.group(1))
    found = []
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:
                continue
            hex_ip, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_ip)
            if width == 8:
                addr = socket.inet_ntop(socket.AF_INET, raw[::-1])
            else:  # four little-endian 32-bit words
                addr = socket.inet_ntop(socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
            found.append((addr, int(hex_port, 16)))
    return found


def _non_loopback_address() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # no packet is sent; picks the outgoing interface
            addr = s.getsockname()[0]
        except OSError:
            return None
    return None if addr.startswith("127.") else addr


def _port_accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2):
            return True
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc to list sockets")
def test_live_viewer_listens_on_loopback_only(arm):
    t, q = _arm_motion(1.0)
    with LiveViewer(arm) as viewer:
        viewer.play(t, q)
        m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", viewer.url)
        assert m, viewer.url
        port = int(m.group(1))
        assert _port_accepts("127.0.0.1", port)
        with urllib.request.urlopen(viewer.url, timeout=5) as response:
            assert b"MeshCat" in response.read()
        listening = _listening_addresses(viewer.server_process.pid)
        assert len(listening) >= 2, listening  # the web server and the ZeroMQ socket
        assert all(addr == "127.0.0.1" for addr, _ in listening), listening
        assert port in {p for _, p in listening}
        other = _non_loopback_address()
        if other is not None:
            assert not _port_accepts(other, port), f"the viewer accepts connections on {other}"
        proc = viewer.server_process
    assert proc.poll() is not None, "close() left the server running"
    assert not _port_accepts("127.0.0.1", port)


def test_serve_prints_url_and_stops_on_ctrl_c(tmp_path):
    script = textwrap.dedent(
        f"""
        import numpy as np
        from motionopt.robot import load_robot
        from motionopt.viewer import serve
        robot = load_robot({str(ARM_URDF)!r})
        t = np.linspace(0, 1, 11)
        q = np.stack([np.pi / 2 * (1 - t), 0 * t], axis=1)
        url = serve(robot, t, q)
        print("returned", url, flush=True)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )
    try:
        line = proc.stdout.readline()
        m = re.search(r"at (http://127\.0\.0\.1:(\d+)/static/)", line)
        assert m, f"serve printed {line!r}; stderr: {proc.stderr.read() if proc.poll() is not None else ''}"
        port = int(m.group(2))
        assert _port_accepts("127.0.0.1", port)
        other = _non_loopback_address()
        if other is not None:
            assert not _port_accepts(other, port)
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert f"returned {m.group(1)}" in out
    deadline = time.monotonic() + 5
    while _port_accepts("127.0.0.1", port) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _port_accepts("127.0.0.1", port), "the meshcat server outlived serve()"


# --------------------------------------------------------------------------- stick figure
TREE_URDF = ROOT / "tests" / "data" / "prismatic_tree.urdf"


def test_stick_figure_page_of_the_tree_robot(tmp_path):
    bare = dataclasses.replace(load_robot(TREE_URDF), visual_model=None)
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(_ramp(t, 1.0), [0.8, 0.4, 0.35, -0.9])
    with pytest.warns(UserWarning, match="no visual geometry"):
        page = write_html(bare, t, q, tmp_path / "tree.html", loop=False)
    img = _screenshot(page, tmp_path, 3000)  # after the end: the last pose stays
    assert (_colour(img, "orange") & _foreground(img)).sum() > 300


# --------------------------------------------------------------------------- camera
_HIDE_GRID = """<script>setInterval(function () {
  try { ["Grid", "Axes"].forEach(function (n) { viewer.scene_tree.find([n]).set_property("visible", false); });
        viewer.set_dirty(); } catch (e) {}
}, 20);</script></body>"""


def _robot_box(page: Path, tmp_path: Path, size: tuple[int, int] = (1024, 768)) -> tuple[float, ...]:
    """Screenshot ``page`` at ``size`` with the grid and axes hidden (a test-only script added to a
    copy); return the robot's pixel box as fractions of the view: top, bottom, left, right."""
    from PIL import Image

    shown = tmp_path / f"{page.stem}-nogrid.html"
    shown.write_text(page.read_text().replace("</body>", _HIDE_GRID, 1))
    out = tmp_path / f"{page.stem}-{size[0]}.png"
    args = [a for a in _chromium_args(tmp_path, 3000) if not a.startswith("--window-size")]
    subprocess.run([*args, f"--window-size={size[0]},{size[1]}", f"--screenshot={out}", shown.as_uri()], timeout=90)
    img = np.asarray(Image.open(out).convert("RGB"), dtype=int)
    fg = _foreground(img)
    fg[:50] = False  # the overlays' rows (clock, controls button)
    rows, cols = np.nonzero(fg)
    H, W = img.shape[:2]
    return rows.min() / H, rows.max() / H, cols.min() / W, cols.max() / W


@pytest.mark.parametrize("name", ["ur5", "two_link"])
def test_a_pose_is_centred_large_and_whole_in_the_page(name, tmp_path):
    """A page of one pose (its swept volume is that pose) shows the robot in the middle of a
    1024×768 view, large, and nowhere cut off."""
    robot = load_robot("ur5" if name == "ur5" else ARM_URDF)
    q = np.array([1.0, -1.2, 1.5, -0.8, 1.2, 0.5]) if name == "ur5" else np.array([0.3, 1.2])
    top, bottom, left, right = _robot_box(write_html(robot, [0.0], [q], tmp_path / f"{name}.html"), tmp_path)
    assert abs((top + bottom) / 2 - 0.5) < 0.08 and abs((left + right) / 2 - 0.5) < 0.08, (top, bottom, left, right)
    assert bottom - top > 0.5 or right - left > 0.5, (top, bottom, left, right)
    assert top > 50 / 768 + 0.01 and bottom < 0.98 and left > 0.02 and right < 0.98, (top, bottom, left, right)


def _page_commands(page: Path) -> list[dict]:
    """The meshcat commands embedded in a page (base64 msgpack, one per fetch)."""
    import base64

    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page.read_text())
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_the_page_camera_frames_the_whole_motion(tmp_path):
    """The camera of the page is the one framing every keyframe, not the first or the neutral pose."""
    from motionopt.viewer.motion import resample

    ur5 = load_robot("ur5")
    t = np.linspace(0.0, 1.0, 21)
    s = _ramp(t, 1.0)[:, None]
    q = (1 - s) * ur5.neutral() + s * np.array([1.0, -1.2, 1.5, -0.8, 1.2, 0.5])
    cmds = _page_commands(write_html(ur5, t, q, tmp_path / "ur5.html"))
    _, qs = resample(t, q, 30)
    target, position = frame_swept_volume(Poses(ur5, ur5.visual_model).sample_points(qs))
    shift = [c for c in cmds if c["type"] == "set_transform" and c["path"] == "/meshcat"][-1]
    np.testing.assert_allclose(np.reshape(shift["matrix"], (4, 4)).T[:3, 3], -target, atol=1e-6)
    cam = [c for c in cmds if c["type"] == "set_property" and c["path"].endswith("rotated/<object>")]
    pos = [c["value"] for c in cam if c["property"] == "position"][-1]
    np.testing.assert_allclose(
        pos, [position[0] - target[0], position[2] - target[2], -(position[1] - target[1])], atol=1e-6
    )
    assert [c["value"] for c in cam if c["property"] == "fov"][-1] == pytest.approx(np.degrees(FOV_Y))
    first = frame_swept_volume(Poses(ur5, ur5.visual_model).sample_points(qs[:1]))[0]
    assert np.linalg.norm(first - target) > 0.05  # the check can tell the whole motion from its start


def test_a_motion_played_once_stays_at_its_end(arm, tmp_path):
    """Played forwards and backwards the motion sweeps the same volume (same camera); after the
    end each page shows its own last pose, not the pose before the animation."""
    t, q = _arm_motion(1.0)
    shots = []
    for name, qq in (("forward", q), ("backward", q[::-1])):
        page = write_html(arm, t, qq, tmp_path / f"{name}.html", loop=False)
        shown = tmp_path / f"{name}-nogrid.html"
        shown.write_text(page.read_text().replace("</body>", _HIDE_GRID, 1))
        shots.append(_screenshot(shown, tmp_path, 4000))
    assert _moved_pixels(shots[0], shots[1]) > 3000, "both pages end in the same pose"
    for img in shots:
        rows, cols = np.nonzero(_foreground(img)[50:])
        H, W = img.shape[:2]
        assert rows.max() + 50 < 0.98 * H and cols.min() > 0.02 * W and cols.max() < 0.98 * W  # not cut off
