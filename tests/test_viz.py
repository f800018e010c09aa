"""The meshcat viewer: a loopback-only server with a clean lifecycle, and the scene it holds.

The scene is read back from the server (its static HTML carries every command it stores, as
msgpack) and checked against independent sources: the Scene the PyBullet world is built from,
the kinematics (fk, tip_position), the camera model's projection, and the linkage's invariant.
Sockets are checked with psutil and by connecting from outside the loopback interface.
"""

import base64
import html
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import types
import urllib.request

import numpy as np
import psutil
import pytest
import umsgpack
from browser import free_port
from processes import meshcat_servers

import rcm_edu
from rcm_edu import (
    InputError,
    JointLimitError,
    PinholeCamera,
    RCMParams,
    fk,
    tip_position,
    viewer_drawing,
    viewer_server,
    viz,
)
from rcm_edu._meshcat_server import LoopbackBridge, ZMQWebSocketBridge
from rcm_edu.scene import Sphere, default_scene

P = RCMParams()
Q1 = np.array([0.4, -0.9, 0.25])
Q2 = np.array([-1.2, -0.5, 0.32])


@pytest.fixture(autouse=True)
def no_server_between_tests():
    """Every test starts and ends with no server in this process (each closes its viewers)."""
    assert viewer_server._server is None, "a previous test left a viewer open"
    yield
    leftover = viewer_server._server
    viewer_server._stop_server()
    assert leftover is None, "the test left a viewer open"


def port_refuses(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(2)
        try:
            s.connect((host, port))
        except OSError:
            return True
    return False


def gone(pid: int, timeout: float = 10.0) -> bool:
    try:
        psutil.Process(pid).wait(timeout=timeout)
    except psutil.NoSuchProcess:
        pass
    except psutil.TimeoutExpired:
        return False
    return not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


def scene_state(viewer) -> dict:
    """What the server holds, per path: ``object``, ``transform`` (4x4), ``properties``; plus animations."""
    state: dict = {"animations": []}
    html = viewer.static_html()
    for blob in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        cmd = umsgpack.unpackb(base64.b64decode(blob))
        if cmd["type"] == "set_animation":
            state["animations"].append(cmd)
            continue
        node = state.setdefault(cmd["path"], {"properties": {}})
        if cmd["type"] == "set_object":
            node["object"] = cmd["object"]
        elif cmd["type"] == "set_transform":
            node["transform"] = np.array(cmd["matrix"]).reshape(4, 4).T
        elif cmd["type"] == "set_property":
            node["properties"][cmd["property"]] = cmd["value"]
    return state


def world_transform(state, path) -> np.ndarray:
    """``path``'s pose in the world frame: the product of the transforms below ROOT down to it.

    (ROOT's own transform only shifts the display so that meshcat's camera orbits the remote centre.)
    """
    T = np.eye(4)
    parts = path.strip("/").split("/")
    for i in range(2, len(parts) + 1):
        node = state.get("/" + "/".join(parts[:i]))
        if node is not None and "transform" in node:
            T = T @ node["transform"]
    return T


def geometry(node) -> dict:
    return node["object"]["geometries"][0]


def points_of(node) -> np.ndarray:
    """The vertex positions of a Line / LineSegments object, (N, 3) (meshcat packs float32 arrays)."""
    position = geometry(node)["data"]["attributes"]["position"]
    return np.frombuffer(position["array"].data, dtype=np.float32).reshape(-1, position["itemSize"])


def non_loopback_ipv4() -> list[str]:
    return [a.address for addrs in psutil.net_if_addrs().values() for a in addrs
            if a.family == socket.AF_INET and not a.address.startswith("127.")]


# --- sockets and lifecycle --------------------------------------------------------------------


def test_every_socket_of_the_server_is_on_loopback():
    with rcm_edu.Viewer() as viewer:
        server = psutil.Process(viewer.server_pid)
        connections = server.net_connections(kind="inet")
        listening = [c for c in connections if c.status == psutil.CONN_LISTEN]
        assert {c.laddr.ip for c in connections} == {"127.0.0.1"}
        web_port = int(re.match(r"http://127\.0\.0\.1:(\d+)/static/$", viewer.url).group(1))
        assert web_port in {c.laddr.port for c in listening}
        assert len(listening) == 2  # the web server and the ZMQ socket, nothing else
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert b"MeshCat" in page.read()
        # From any other interface of this machine the ports are closed.
        for ip in non_loopback_ipv4():
            for c in listening:
                assert port_refuses(c.laddr.port, ip), f"port {c.laddr.port} answers on {ip}"


def test_the_loopback_bridge_serves_the_handlers_of_meshcats_bridge():
    """LoopbackBridge.make_app repeats meshcat's handler table (with local-only subclasses); this catches drift."""
    owner = types.SimpleNamespace()

    def table(app):
        return [(r.matcher.regex.pattern, r.target, r.target_kwargs) for r in app.wildcard_router.rules]

    ours = table(LoopbackBridge.make_app(owner))
    theirs = table(ZMQWebSocketBridge.make_app(owner))
    assert [(p, k) for p, _, k in ours] == [(p, k) for p, _, k in theirs]
    for (_, ours_target, _), (_, their_target, _) in zip(ours, theirs, strict=True):
        assert issubclass(ours_target, their_target) and ours_target is not their_target


def test_viewers_share_one_server_that_stops_with_the_last_one():
    first = rcm_edu.Viewer()
    second = rcm_edu.viz.Viewer()
    assert first.server_pid == second.server_pid and first.url == second.url
    pid, port = first.server_pid, int(first.url.rsplit(":", 1)[1].split("/")[0])
    first.close()
    first.close()  # closing twice is harmless
    assert psutil.Process(pid).is_running() and not port_refuses(port)
    second.show(Q1)  # the other viewer still works
    second.close()
    assert gone(pid) and port_refuses(port)
    assert meshcat_servers(psutil.Process()) == []
    with pytest.raises(RuntimeError, match="closed"):
        second.show(Q1)


def test_context_manager_closes_and_a_new_viewer_starts_a_new_server():
    with rcm_edu.Viewer() as viewer:
        pid = viewer.server_pid
    assert gone(pid)
    with rcm_edu.Viewer() as again:
        assert again.server_pid != pid


def test_a_dead_server_turns_the_view_off_and_a_new_viewer_starts_a_new_one():
    viewer = rcm_edu.Viewer()
    os.kill(viewer.server_pid, signal.SIGKILL)
    assert gone(viewer.server_pid)
    viewer.show(Q1)  # no error, no wait: the view is off (tests/test_viz_server.py checks the rest)
    assert "exited" in viewer.offline
    with rcm_edu.Viewer() as fresh:  # a new viewer starts a new server
        assert fresh.server_pid != viewer.server_pid
        viewer.close()  # the dead server's last viewer: harmless, and the new server stays up
        fresh.show(Q1)


def run_script(body: str) -> tuple[int, int, int]:
    """Run ``body`` in a fresh Python that opens a Viewer first; its exit code, the server's pid and port."""
    script = textwrap.dedent("""
        import os, signal, sys
        import rcm_edu
        viewer = rcm_edu.Viewer()
        print(viewer.server_pid, viewer.url.rsplit(":", 1)[1].split("/")[0], flush=True)
    """) + textwrap.dedent(body)
    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as proc:
        pid, port = (int(x) for x in proc.stdout.readline().split())
        proc.wait(timeout=60)
    return proc.returncode, pid, port


def test_the_server_stops_at_interpreter_exit_without_close():
    returncode, pid, port = run_script("sys.exit(0)")
    assert returncode == 0
    assert gone(pid) and port_refuses(port)


def test_the_server_stops_when_its_parent_is_killed():
    returncode, pid, port = run_script("os.kill(os.getpid(), signal.SIGKILL)")
    assert returncode == -signal.SIGKILL  # no atexit ran: the server must notice by itself
    assert gone(pid, timeout=15) and port_refuses(port)


def test_a_port_in_use_moves_the_server_up_and_says_so(caplog):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with caplog.at_level("INFO", logger="rcm_edu.viewer_server"), rcm_edu.Viewer(port=port) as viewer:
            used = int(viewer.url.rsplit(":", 1)[1].split("/")[0])
            assert used > port
            assert re.search(rf"ports? {port}\b.* on 127\.0\.0\.1 (is|are) in use", caplog.text)
            assert f"port {used} instead" in caplog.text
            assert viewer.port_note in caplog.text and viewer.port_note in viewer.cell(static=False).data


# --- the scene --------------------------------------------------------------------------------


@pytest.fixture
def viewer():
    """A viewer on a port nothing else holds, so that its cell is the plain iframe (no moved-port note)."""
    with rcm_edu.Viewer(port=free_port()) as v:
        yield v


def test_the_scene_tree_holds_every_part(viewer):
    viewer.show(Q1)
    viewer.show(Q2)
    viewer.mark_point([-0.2, 0.05, 0.01])
    state = scene_state(viewer)
    root = viz.ROOT
    parts = ["base/motor_a", "base/mount", "yaw_link/hub", "yaw_link/arm/bar", "yaw_link/base_link/bar",
             "yaw_link/motor_b",
             *(f"linkage/{name}/{'body' if name == 'holder' else 'bar'}" for name, *_ in viewer_drawing.LINKS),
             "needle/shaft", "needle/tip", "needle/tip_frame", "remote_centre", "world_frame",
             "camera/camera_frame", "camera/frustum", "table", "marker", "trail",
             *(f"targets/{viewer_drawing.path_name(t.name)}" for t in viewer.scene.targets)]
    missing = [p for p in parts if "object" not in state.get(f"{root}/{p}", {})]
    assert missing == []
    for triad in ("world_frame", "needle/tip_frame", "camera/camera_frame"):
        assert state[f"{root}/{triad}"]["object"]["object"]["type"] == "LineSegments"


def test_remote_centre_table_and_targets_come_from_params_and_the_scene(viewer):
    state = scene_state(viewer)
    root = viz.ROOT
    np.testing.assert_allclose(state[root]["transform"][:3, 3], -P.remote_centre)  # the display's pivot
    centre = state[f"{root}/remote_centre"]
    assert centre["object"]["materials"][0]["color"] == 0xFF0000
    np.testing.assert_allclose(world_transform(state, f"{root}/remote_centre")[:3, 3], P.remote_centre)
    scene = default_scene()  # the PyBullet world builds from this same function
    table = state[f"{root}/table"]
    box = geometry(table)
    np.testing.assert_allclose([box["width"], box["height"], box["depth"]], 2 * np.array(scene.table.half_extents))
    np.testing.assert_allclose(table["transform"], scene.table.pose)
    drawn = {p.rsplit("/", 1)[1] for p in state if p.startswith(f"{root}/targets/") and "object" in state[p]}
    assert drawn == {viewer_drawing.path_name(t.name) for t in scene.targets}
    for t in scene.targets:
        node = state[f"{root}/targets/{viewer_drawing.path_name(t.name)}"]
        np.testing.assert_allclose(node["transform"][:3, 3], t.center)
        if isinstance(t, Sphere):
            assert geometry(node)["radius"] == pytest.approx(t.radius)


def test_the_moving_parts_follow_the_kinematics(viewer):
    viewer.show(Q1)
    state = scene_state(viewer)
    root = viz.ROOT
    np.testing.assert_allclose(world_transform(state, f"{root}/needle"), fk(Q1, P), atol=1e-12)
    np.testing.assert_allclose(world_transform(state, f"{root}/camera"), rcm_edu.camera_pose(Q1, P), atol=1e-12)
    # The holder's node: x along the holder; its axis passes through the remote centre.
    holder = world_transform(state, f"{root}/linkage/holder")
    offset = P.remote_centre - holder[:3, 3]
    assert np.linalg.norm(np.cross(offset, holder[:3, 0])) < 1e-9
    np.testing.assert_allclose(holder[:3, 0], fk(Q1, P)[:3, 2], atol=1e-12)
    # The needle's rod ends at the tip; the tip sphere sits at tip_position.
    shaft = world_transform(state, f"{root}/needle/shaft")
    rod_end = shaft @ np.array([0.0, 0.5, 0.0, 1.0])  # the unit cylinder's end at y = +1/2
    np.testing.assert_allclose(rod_end[:3], tip_position(Q1, P), atol=1e-12)
    np.testing.assert_allclose(world_transform(state, f"{root}/needle/tip")[:3, 3], tip_position(Q1, P), atol=1e-12)


def test_the_frustum_projects_onto_the_image_corners():
    camera = PinholeCamera.from_fov(320, 240, 45.0)
    with rcm_edu.Viewer(camera=camera, frustum_depth=0.1) as viewer:
        state = scene_state(viewer)
    points = points_of(state[f"{viz.ROOT}/camera/frustum"]).astype(float)
    far = points[np.abs(points[:, 2] - 0.1) < 1e-6]
    pixels = np.unique(camera.camera_to_pixel(far).round(3), axis=0)
    expected = [[-0.5, -0.5], [-0.5, 239.5], [319.5, -0.5], [319.5, 239.5]]
    np.testing.assert_allclose(pixels, expected, atol=1e-3)
    assert (np.linalg.norm(points, axis=1) < 1e-9).sum() == 4  # four rays from the optical centre


def test_the_trail_and_the_marker(viewer):
    poses = [P.home, Q1, Q2, Q2]  # the same pose twice adds one point
    for q in poses[1:]:
        viewer.show(q)
    state = scene_state(viewer)
    np.testing.assert_allclose(points_of(state[f"{viz.ROOT}/trail"]), tip_position(np.array(poses[:3]), P), atol=1e-6)
    np.testing.assert_allclose(viewer.trail, tip_position(np.array(poses[:3]), P))
    viewer.clear_trail()
    assert f"{viz.ROOT}/trail" not in scene_state(viewer) and len(viewer.trail) == 0
    viewer.mark_point([-0.2, 0.05, 0.01])
    marker = scene_state(viewer)[f"{viz.ROOT}/marker"]
    np.testing.assert_allclose(marker["transform"][:3, 3], [-0.2, 0.05, 0.01])
    assert marker["properties"]["visible"] is True
    viewer.clear_mark()
    assert scene_state(viewer)[f"{viz.ROOT}/marker"]["properties"]["visible"] is False
    with pytest.raises(InputError, match="finite"):
        viewer.mark_point([0.0, np.nan, 0.0])


def test_set_targets_replaces_the_drawn_targets(viewer):
    new = default_scene(seed=3, n_targets=2).targets
    viewer.set_targets(new)
    state = scene_state(viewer)
    drawn = {p.rsplit("/", 1)[1] for p in state if p.startswith(f"{viz.ROOT}/targets/") and "object" in state[p]}
    assert drawn == {viewer_drawing.path_name(t.name) for t in new}
    with pytest.raises(InputError, match="Box or Sphere"):
        viewer.set_targets([(0.0, 0.0, 0.0)])


BAD_POSES = [
    ([0.0, -0.5, 0.6], JointLimitError, r"d = 0\.6000 m is outside \[0\.0500, 0\.4500\] m by 0\.15 m"),
    ([0.0, 0.2, 0.2], JointLimitError, "theta2"),
    ([np.nan, -0.5, 0.2], InputError, "finite"),
    ([[0.0, -0.5, 0.2]] * 2, InputError, r"shape \(3,\)"),
    ([0.0, -0.5], InputError, "shape"),
]


def test_a_bad_pose_raises_and_leaves_the_scene_as_it_was(viewer):
    viewer.show(Q1)
    before = scene_state(viewer)
    for q, error, message in BAD_POSES:
        with pytest.raises(error, match=message):
            viewer.show(q)
    after = scene_state(viewer)
    assert after.keys() == before.keys()
    for path, node in before.items():
        if path != "animations" and "transform" in node:
            np.testing.assert_array_equal(after[path]["transform"], node["transform"], err_msg=path)
    np.testing.assert_array_equal(viewer.q, Q1)
    assert len(viewer.trail) == 2  # home and Q1


def test_play_sends_a_clip_that_follows_the_trajectory(viewer):
    s = np.linspace(0, 1, 12)[:, None]
    trajectory = (1 - s) * P.home + s * Q1
    viewer.play(trajectory, dt=0.05)
    state = scene_state(viewer)
    (command,) = state["animations"]
    clips = {a["path"]: a["clip"] for a in command["animations"]}
    needle = clips[f"{viz.ROOT}/needle"]
    assert needle["fps"] == pytest.approx(20.0)
    tracks = {t["name"]: t["keys"] for t in needle["tracks"]}
    assert [k["time"] for k in tracks[".position"]] == list(range(12))
    np.testing.assert_allclose([k["value"] for k in tracks[".position"]], tip_position(trajectory, P), atol=1e-12)
    shaft = {t["name"]: t["keys"] for t in clips[f"{viz.ROOT}/needle/shaft"]["tracks"]}
    lengths = [k["value"][1] for k in shaft[".scale"]]
    np.testing.assert_allclose(lengths, P.link_lengths[1] + trajectory[:, 2])  # rod from the holder's front pin
    # The static scene ends where the clip ends.
    np.testing.assert_allclose(world_transform(state, f"{viz.ROOT}/needle"), fk(Q1, P), atol=1e-12)
    np.testing.assert_array_equal(viewer.q, Q1)
    bad = trajectory.copy()
    bad[5, 2] = 0.9
    with pytest.raises(JointLimitError, match=r"at index 5 "):
        viewer.play(bad)
    assert len(scene_state(viewer)["animations"]) == 1


def test_cell_embeds_the_url_and_the_static_page_stands_alone(viewer, tmp_path):
    frame = viewer.cell(height=300)
    assert frame.src == viewer.url and frame.height == 300
    path = viewer.save_html(tmp_path / "scene.html")
    html = path.read_text()
    assert "MeshCat.Viewer" in html and "127.0.0.1" not in html  # no link back to the server
    assert len(re.findall("octet-binary;base64", html)) > 30
    assert repr(viewer) == f"<rcm_edu.Viewer {viewer.url}>"


def test_the_package_imports_the_viewer_lazily():
    code = "import sys, rcm_edu; assert 'meshcat' not in sys.modules; rcm_edu.Viewer; assert 'meshcat' in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_the_view_mirrors_the_pybullet_world():
    """Oracle: PyBullet's own bodies and link frames, for a sim and a viewer built from one scene."""
    pybullet = pytest.importorskip("pybullet")
    from rcm_edu.sim import RCMSim

    with RCMSim(P, seed=2) as sim, rcm_edu.Viewer(sim.params, sim.scene, sim.camera) as viewer:
        sim.reset(Q2)
        viewer.show(Q2)
        state = scene_state(viewer)
        root = viz.ROOT
        for body, shape in zip(sim.target_ids, sim.scene.targets, strict=True):
            position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=sim.client)
            node = state[f"{root}/targets/{viewer_drawing.path_name(shape.name)}"]
            np.testing.assert_allclose(node["transform"][:3, 3], position, atol=1e-9)
            rotation = np.reshape(pybullet.getMatrixFromQuaternion(orientation), (3, 3))
            np.testing.assert_allclose(node["transform"][:3, :3], rotation, atol=1e-9)
            (visual,) = pybullet.getVisualShapeData(body, physicsClientId=sim.client)
            rgba = np.round(np.array(visual[7][:3]) * 255).astype(int)
            assert node["object"]["materials"][0]["color"] == (rgba[0] << 16) + (rgba[1] << 8) + rgba[2]
            size = geometry(node)
            if visual[2] == pybullet.GEOM_BOX:
                np.testing.assert_allclose([size["width"], size["height"], size["depth"]], visual[3], atol=1e-9)
            else:
                assert size["radius"] == pytest.approx(visual[3][0])
        np.testing.assert_allclose(world_transform(state, f"{root}/needle"), sim.link_pose(sim.tip_link), atol=1e-6)
        np.testing.assert_allclose(world_transform(state, f"{root}/camera"), sim.camera_pose(), atol=1e-6)
        # The drawn linkage holds the needle on the line through the simulated tip.
        holder = world_transform(state, f"{root}/linkage/holder")
        offset = sim.tip_position() - holder[:3, 3]
        assert np.linalg.norm(np.cross(offset, holder[:3, 0])) < 1e-6


def test_cell_behind_a_hub_shows_a_static_snapshot_of_the_scene(monkeypatch):
    from rcm_edu.viz import Viewer

    with Viewer() as viewer:
        monkeypatch.delenv("JUPYTERHUB_SERVICE_PREFIX", raising=False)
        monkeypatch.delenv("BINDER_SERVICE_HOST", raising=False)
        assert viewer.url in viewer.cell()._repr_html_()
        monkeypatch.setenv("JUPYTERHUB_SERVICE_PREFIX", "/user/student/")
        page = viewer.cell().data
        assert page.startswith("<div><iframe srcdoc=") and viewer.url not in page
        srcdoc = html.unescape(page.split('srcdoc="', 1)[1].split('" style=', 1)[0])
        assert srcdoc == viewer.static_html()
