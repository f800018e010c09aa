"""The widget transport without a browser: the scene tree, the messages a Viewer sends, the transport choice.

The oracle of the tree is :class:`BrowserScene`, a flat model of what meshcat's browser viewer does with each
command (``meshcat/viewer/src/index.js``: ``find`` makes missing nodes; ``set_object`` at P replaces the
object node ``P/<object>``; ``delete`` drops a subtree; meshcat's default scene is there from the start). A
replay is right when a fresh browser fed the replay ends where a browser fed every command did.
"""

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from hypothesis import given, settings
from hypothesis import strategies as st

import rcm_edu
from rcm_edu.errors import InputError, InputTypeError
from rcm_edu.viewer_widget import BUNDLE, PLAIN_TEXT, SceneTree, ViewerWidget
from rcm_edu.viz import ROOT, Viewer, choose_transport

Q1 = [0.3, -1.0, 0.25]
#: Part of meshcat's default scene, as a fresh browser viewer has it (object nodes).
DEFAULTS = {("Grid", "<object>"): "grid", ("Axes", "<object>"): "axes",
            ("Cameras", "default", "rotated", "<object>"): "camera"}


class BrowserScene:
    """What meshcat's browser viewer holds after each command: per path its object, transform and properties."""

    def __init__(self):
        self.nodes = {path: {"object": obj, "transform": None, "properties": {}} for path, obj in DEFAULTS.items()}
        self.animation = None

    def run(self, command: bytes) -> None:
        c = umsgpack.unpackb(command)
        path = tuple(p for p in c["path"].split("/") if p)
        if c["type"] == "set_animation":
            self.animation = c["animations"]
        elif c["type"] == "delete":
            assert path, "meshcat's browser viewer refuses to delete the whole scene"
            self._drop(path)
        elif c["type"] == "set_object":
            self._drop(path + ("<object>",))
            self._node(path + ("<object>",))["object"] = c["object"]
        elif c["type"] == "set_transform":
            self._node(path)["transform"] = c["matrix"]
        elif c["type"] == "set_property":
            self._node(path)["properties"][c["property"]] = c["value"]
        else:
            raise AssertionError(f"not a scene command: {c['type']}")

    def state(self) -> tuple:
        """Everything drawn: paths with something set (empty groups draw nothing), and the animation."""
        drawn = {p: n for p, n in self.nodes.items() if n["object"] is not None or n["transform"] is not None
                 or n["properties"]}
        return drawn, self.animation

    def _node(self, path):
        return self.nodes.setdefault(path, {"object": None, "transform": None, "properties": {}})

    def _drop(self, path):
        for p in [p for p in self.nodes if p[:len(path)] == path]:
            del self.nodes[p]


def browser_after(commands) -> tuple:
    scene = BrowserScene()
    for c in commands:
        scene.run(c)
    return scene.state()


def command(kind: str, path: str, value=None, key: str = "visible") -> bytes:
    data = {"type": kind, "path": path}
    if kind == "set_object":
        data["object"] = {"id": value}
    elif kind == "set_transform":
        data["matrix"] = [value]
    elif kind == "set_property":
        data.update(property=key, value=value)
    elif kind == "set_animation":
        data.update(path="", animations=[value], options={})
    return umsgpack.packb(data)


def fed(commands) -> SceneTree:
    tree = SceneTree()
    for c in commands:
        d = umsgpack.unpackb(c)
        tree.apply(d["type"], d["path"], c)
    return tree


segments = st.sampled_from(["a", "b", "<object>", "Grid", "Axes"])
paths = st.lists(segments, min_size=1, max_size=3).map(lambda parts: "/" + "/".join(parts))
commands = st.lists(st.tuples(st.sampled_from(["set_object", "set_transform", "set_property", "set_property",
                                               "delete", "set_animation"]), paths,
                              st.sampled_from(["visible", "color"])), max_size=40)


@settings(max_examples=300, deadline=None)
@given(commands)
def test_a_replay_rebuilds_in_a_fresh_browser_what_the_commands_built(spec):
    sent = [command(kind, path, value=i, key=key) for i, (kind, path, key) in enumerate(spec)]
    replay = fed(sent).replay()
    assert browser_after(replay) == browser_after(sent)
    assert len(replay) <= len(sent)  # each command kept at most once


def test_delete_drops_the_subtree_and_the_rest_stays():
    sent = [command("set_object", "/a/b", 1), command("set_object", "/a/c", 2), command("set_transform", "/a", 3),
            command("set_object", "/d", 4), command("delete", "/a")]
    replayed = [umsgpack.unpackb(c) for c in fed(sent).replay()]
    assert [(c["type"], c["path"]) for c in replayed] == [("delete", "/a"), ("set_object", "/d")]


def test_a_deleted_default_element_stays_deleted_after_a_replay():
    """meshcat-python's own server tree forgets deletes: its replay brings back meshcat's grid."""
    sent = [command("delete", "/Grid"), command("set_property", "/Axes", False)]
    assert ("Grid", "<object>") not in browser_after(fed(sent).replay())[0]


def test_the_replay_keeps_the_last_value_of_each_property_and_puts_the_animation_last():
    sent = [command("set_animation", "", 0)]
    for i in range(500):
        sent += [command("set_property", "/m", i % 2 == 0), command("set_transform", "/m", i)]
    sent.append(command("set_object", "/m", 9))
    replayed = [umsgpack.unpackb(c) for c in fed(sent).replay()]
    assert [c["type"] for c in replayed] == ["set_object", "set_property", "set_transform", "set_animation"]
    assert replayed[1]["value"] is False and replayed[2]["matrix"] == [499]


def test_the_tree_refuses_what_the_browser_refuses_or_is_no_scene_command():
    with pytest.raises(InputError, match="whole scene"):
        SceneTree().apply("delete", "/", command("delete", "/"))
    with pytest.raises(InputError, match="capture_image"):
        SceneTree().apply("capture_image", "/", b"")


# -- a Viewer in widget mode (no kernel: the widget's comm goes nowhere) ---------------------------------------


class Page:
    """Stands in for a page: collects what the widget sends and sends the widget what a page sends."""

    def __init__(self, widget: ViewerWidget, monkeypatch):
        self.widget, self.messages = widget, []
        monkeypatch.setattr(widget, "send", lambda content, buffers=None: self.messages.append((content, buffers)))

    def say(self, content: dict) -> tuple[dict, list]:
        """Send ``content`` as a page's custom message; return the widget's answer."""
        before = len(self.messages)
        self.widget.comm.handle_msg({"content": {"data": {"method": "custom", "content": content}}, "buffers": []})
        assert len(self.messages) == before + 1
        return self.messages[-1]


@pytest.fixture
def viewer():
    with Viewer(transport="widget") as v:
        yield v


def test_a_widget_viewer_has_no_port_server_or_url(viewer):
    assert viewer.transport == "widget" and isinstance(viewer.widget, ViewerWidget)
    assert (viewer.port, viewer.url, viewer.port_note, viewer.server_pid) == (None, None, None, None)
    assert viewer.offline == ""
    assert repr(viewer) == "<rcm_edu.Viewer widget>"


def test_show_is_one_message_with_every_moving_part(viewer, monkeypatch):
    page = Page(viewer.widget, monkeypatch)
    viewer.show(Q1)
    assert len(page.messages) == 1
    content, buffers = page.messages[0]
    assert content["kind"] == "commands"
    sent = [umsgpack.unpackb(bytes(b)) for b in buffers]
    moved = {c["path"] for c in sent if c["type"] == "set_transform"}
    assert {f"{ROOT}/needle", f"{ROOT}/camera", f"{ROOT}/yaw_link", f"{ROOT}/linkage/crank"} <= moved
    needle = next(c for c in sent if c["path"] == f"{ROOT}/needle")
    tip = np.array(needle["matrix"]).reshape(4, 4, order="F")[:3, 3]  # three.js: column-major
    np.testing.assert_allclose(tip, rcm_edu.tip_position(Q1), atol=1e-6)


def test_a_refused_command_leaves_the_pages_and_the_tree_alike(viewer, monkeypatch):
    page = Page(viewer.widget, monkeypatch)
    with pytest.raises(InputError, match="whole scene"):
        viewer.widget.send_commands([("set_transform", "/x", command("set_transform", "/x", 1)),
                                     ("delete", "/", command("delete", "/"))])
    assert [umsgpack.unpackb(bytes(b))["path"] for b in page.messages[-1][1]] == ["/x"]
    assert command("set_transform", "/x", 1) in viewer.widget.tree.replay()


def test_a_page_that_loads_late_gets_every_command_sent_before(viewer, monkeypatch):
    """The page's answer to "ready" rebuilds in a fresh browser what construction and later calls built."""
    page = Page(viewer.widget, monkeypatch)
    start = page.say({"kind": "ready", "client": "early"})[1]  # a page that was there from here on
    viewer.show(Q1)
    viewer.mark_point([0.0, 0.0, 0.03])
    viewer.set_targets(rcm_edu.scene.default_scene().targets[:1])
    viewer.play(np.array([Q1, [0.2, -0.9, 0.2], [0.1, -0.8, 0.15]]))
    viewer.clear_mark()
    viewer.clear_trail()
    viewer.show([0.2, -0.9, 0.2])
    live = [bytes(b) for content, buffers in page.messages[1:] for b in buffers]
    content, late = page.say({"kind": "ready", "client": "late"})
    assert content["kind"] == "scene" and content["to"] == "late"
    assert browser_after(late) == browser_after([bytes(b) for b in start] + live)
    assert content["seq"] > max(c["seq"] for c, _ in page.messages[1:-1])  # the page orders it after those


def test_the_bundle_is_sent_on_request_and_is_not_in_the_widget_state(viewer, monkeypatch):
    page = Page(viewer.widget, monkeypatch)
    content, buffers = page.say({"kind": "bundle"})
    assert content == {"kind": "bundle"} and bytes(buffers[0]) == BUNDLE.read_bytes()
    assert len(BUNDLE.read_bytes()) > 500_000
    state = json.dumps(viewer.widget.get_state(), default=str)
    assert len(state) < 20_000 and BUNDLE.read_text(encoding="utf-8")[100:400] not in state


def test_a_frontend_without_widgets_shows_one_line(viewer):
    data, _ = viewer.widget._repr_mimebundle_()
    assert data["text/plain"] == PLAIN_TEXT and "\n" not in PLAIN_TEXT and "save_html" in PLAIN_TEXT


def test_cell_is_the_widget_at_the_height_asked_or_a_snapshot(viewer):
    assert viewer.cell(height=300) is viewer.widget and viewer.widget.height == 300
    assert "<iframe srcdoc=" in viewer.cell(static=True).data
    with pytest.raises(InputTypeError):
        viewer.cell(static="yes")


def test_save_html_in_widget_mode_holds_the_replay_and_meshcat_viewer(viewer, tmp_path):
    viewer.show(Q1)
    viewer.mark_point([0.0, 0.0, 0.03])
    page = viewer.save_html(tmp_path / "scene.html").read_text(encoding="utf-8")
    assert BUNDLE.read_text(encoding="utf-8") in page
    import base64

    listed = json.loads(re.search(r"for \(const command of (\[.*?\])\)", page).group(1))
    assert [base64.b64decode(c) for c in listed] == viewer.widget.tree.replay()


def test_a_closed_widget_viewer_closes_its_widget():
    viewer = Viewer(transport="widget")
    widget = viewer.widget
    viewer.close()
    assert widget.comm is None
    with pytest.raises(rcm_edu.errors.ClosedError):
        viewer.show(Q1)


# -- the transport choice -------------------------------------------------------------------------------------


def test_auto_is_the_server_outside_a_kernel():
    assert choose_transport() == "server" and choose_transport("widget") == "widget"


@pytest.mark.parametrize("name", ["zmq", "", "Widget", "auto "])
def test_an_unknown_transport_is_refused(name):
    with pytest.raises(InputError, match="transport must be one of"):
        Viewer(transport=name)


def test_a_transport_that_is_no_string_is_refused():
    with pytest.raises(InputTypeError):
        Viewer(transport=1)


def run_python(code: str, *args: str) -> str:
    return subprocess.run([sys.executable, *args, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, check=True).stdout


@pytest.mark.timeout(180)
def test_auto_is_the_widget_in_a_kernel_and_the_server_in_a_terminal_ipython():
    kernel = run_python("""
        from jupyter_client.manager import start_new_kernel
        km, kc = start_new_kernel(kernel_name="python3")
        try:
            out = []
            kc.execute_interactive("import rcm_edu; v = rcm_edu.Viewer(); print(v.transport, v.url, v.server_pid)",
                                   timeout=120, output_hook=lambda m: out.append(m["content"].get("text", "")))
            print("".join(out).strip())
        finally:
            kc.stop_channels()
            km.shutdown_kernel(now=True)
    """)
    assert kernel.splitlines()[-1] == "widget None None"
    ipython = Path(sys.executable).with_name("ipython")
    code = "import rcm_edu.viz; print(rcm_edu.viz.choose_transport())"
    terminal = subprocess.run([str(ipython), "--quick", "-c", code], capture_output=True, text=True, timeout=120,
                              check=True).stdout
    assert terminal.strip().splitlines()[-1] == "server"


def descendants(widget) -> list:
    """Every widget inside ``widget`` (children of boxes, recursively), ``widget`` first."""
    out, stack = [], [widget]
    while stack:
        w = stack.pop()
        out.append(w)
        stack.extend(getattr(w, "children", ()))
    return out


def test_the_click_app_shows_the_viewer_widget_itself_and_sends_one_show_per_physics_chunk(monkeypatch):
    """Widget mode: the app's page holds the viewer's widget (no Output, no iframe); during a click each physics
    chunk sends the 3-D view one message, its needle tip at PyBullet's tip link then."""
    import ipywidgets

    from rcm_edu import CameraSpec, ClickApp
    from rcm_edu.pipeline import centre_pixel

    with Viewer(transport="widget") as viewer, ClickApp(viewer=viewer, camera=CameraSpec(320, 180)) as app:
        inside = descendants(app.widget)
        assert any(w is viewer.widget for w in inside)
        assert not [w for w in inside if isinstance(w, ipywidgets.Output)]
        assert not [w for w in inside if isinstance(w, ipywidgets.HTML) and "<iframe" in w.value]
        page = Page(viewer.widget, monkeypatch)
        chunks = []
        on_chunk = app.session.on_chunk

        def counted(clock):
            sent = len(page.messages)
            on_chunk(clock)
            chunks.append((page.messages[sent:], app.sim.link_pose(app.sim.tip_link)[:3, 3]))  # PyBullet's tip

        monkeypatch.setattr(app.session, "on_chunk", counted)
        result = app.click(*centre_pixel(app.frame, app.sim.target_ids[0]))
        assert result.ok, result.message
        assert len(chunks) >= 2
        for messages, tip in chunks:
            assert len(messages) == 1  # one batched show per chunk
            sent = {c["path"]: c for c in (umsgpack.unpackb(bytes(b)) for b in messages[0][1])}
            assert {f"{ROOT}/needle", f"{ROOT}/camera", f"{ROOT}/yaw_link", f"{ROOT}/linkage/crank"} <= set(sent)
            T = np.array(sent[f"{ROOT}/needle"]["matrix"]).reshape(4, 4, order="F")  # three.js: column-major
            np.testing.assert_allclose(T[:3, 3], tip, atol=1e-6)  # PyBullet's float32 frames
    assert viewer.widget.comm is None  # closed with the viewer, not before


def test_teleop_shows_the_viewer_widget_itself_and_leaves_its_height_and_life_to_the_viewer():
    from rcm_edu import CameraSpec, RCMSim, Teleop

    with RCMSim(camera=CameraSpec(160, 90), seed=0) as sim, Viewer(transport="widget") as viewer:
        viewer.cell(height=333)
        teleop = Teleop(sim, viewer=viewer, preview=CameraSpec(200, 100))
        assert any(w is viewer.widget for w in descendants(teleop.widget))
        assert viewer.widget.height == 333
        teleop.close()
        assert viewer.widget.comm is not None  # the viewer's widget: closed with the viewer


def test_a_teleop_attached_to_the_click_app_leaves_the_app_3d_view_as_it_was():
    """attach() builds a Teleop on the app's viewer; the app's 3-D view keeps its height (420 px) and stays open."""
    from rcm_edu import CameraSpec, ClickApp
    from rcm_edu.teleop import attach

    with Viewer(transport="widget") as viewer, ClickApp(viewer=viewer, camera=CameraSpec(320, 180)) as app:
        height = app.viewer.widget.height
        attach(app)
        assert app.viewer.widget.height == height == 420
        assert any(w is app.viewer.widget for w in descendants(app.widget))
