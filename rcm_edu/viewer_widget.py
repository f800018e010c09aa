"""The meshcat view over the notebook's own widget connection: no port, no server process.

:class:`SceneTree` keeps the scene as meshcat's browser viewer has it after a stream of meshcat's
msgpack commands (``set_object``, ``set_transform``, ``set_property``, ``set_animation``,
``delete``), and gives back the commands that rebuild it (:meth:`SceneTree.replay`).
:class:`ViewerWidget` is an ``anywidget`` that runs meshcat's own viewer bundle
(``meshcat/viewer/dist/main.min.js``) in the page and sends it those commands as binary
widget messages; every page that renders it (a view displayed again, a second view, a page
reload) asks for the whole scene first, so commands sent before the page loaded are not lost.

The bundle (853 KB) is not part of the widget's state: a page asks for it once, on its first
view, and keeps it (``viewer_widget.js``).
"""

from __future__ import annotations

import base64
import contextlib
import importlib.util
import itertools
import json
from importlib import metadata
from pathlib import Path

import anywidget
import traitlets
import umsgpack

from .errors import InputError

#: meshcat's browser viewer, as the meshcat package ships it (found without importing meshcat).
BUNDLE = Path(importlib.util.find_spec("meshcat").submodule_search_locations[0]) / "viewer" / "dist" / "main.min.js"
#: The commands a tree keeps; others (controls, images) are not part of the scene.
SCENE_COMMANDS = ("set_object", "set_transform", "set_property", "set_animation", "delete")
#: What a frontend without widgets shows instead of the view (one line).
PLAIN_TEXT = ("rcm_edu 3-D view: a widget; it shows in JupyterLab, Notebook 7, VS Code or Voilà with the kernel "
              "running (elsewhere: viewer.save_html(path), or Viewer(transport='server'))")


class _Node:
    __slots__ = ("children", "cleared", "object", "properties", "transform")

    def __init__(self):
        self.children: dict[str, _Node] = {}
        self.object: bytes | None = None
        self.transform: bytes | None = None
        self.properties: dict[str, bytes] = {}
        self.cleared: bytes | None = None  # the delete command that removed whatever was at this path before


def split_path(path: str) -> tuple[str, ...]:
    """A meshcat path's elements, as the browser viewer splits it ("/a//b/" -> ("a", "b")).

    >>> split_path("/rcm_edu/needle/<object>")
    ('rcm_edu', 'needle', '<object>')
    """
    return tuple(p for p in path.split("/") if p)


class SceneTree:
    """The scene meshcat's browser viewer shows after a stream of commands, and the commands that rebuild it.

    Follows the browser's own rules (``meshcat/viewer/src/index.js``): each node keeps its object, its
    transform and its properties (the last value of each); ``set_object`` at ``P`` puts the object at
    ``P/<object>`` (so the properties of ``P/<object>`` belong to the old object and go); ``delete`` drops
    the subtree. meshcat-python's server tree differs in two ways, both places where its replay and its live
    view disagree: it forgets ``P``'s own properties on ``set_object`` (the browser keeps them), and it
    forgets a delete (a replay then shows an element of meshcat's default scene, such as ``/Grid``, that was
    deleted). Here a deleted path keeps its delete command, replayed before what was drawn there since.

    >>> tree = SceneTree()
    >>> tree.apply("set_transform", "/a/b", b"T1")
    >>> tree.apply("set_transform", "/a/b", b"T2")
    >>> tree.replay()
    [b'T2']
    >>> tree.apply("delete", "/a", b"D")
    >>> tree.replay()
    [b'D']
    """

    def __init__(self):
        self._root = _Node()
        self._animation: bytes | None = None

    def apply(self, kind: str, path: str, command: bytes) -> None:
        """Record ``command`` (its msgpack bytes), of type ``kind``, addressed to ``path``."""
        if kind not in SCENE_COMMANDS:
            raise InputError(f"SceneTree.apply: kind must be one of {', '.join(SCENE_COMMANDS)}, got {kind!r}")
        parts = split_path(path)
        if kind == "set_animation":
            self._animation = command  # one animation for the whole scene: the browser replaces the last
        elif kind == "delete":
            if not parts:
                raise InputError("SceneTree.apply: delete of the whole scene ('/'): meshcat's browser viewer "
                                 "refuses it ('Deleting the entire scene is not implemented'); delete a path")
            parent = self._find(parts[:-1])
            node = parent.children[parts[-1]] = _Node()
            node.cleared = command
        else:
            node = self._find(parts)
            if kind == "set_object":
                node.object = command
                node.children.pop("<object>", None)
            elif kind == "set_transform":
                node.transform = command
            else:
                name = umsgpack.unpackb(command)["property"]
                node.properties.pop(name, None)  # the replay order: the order of the last writes
                node.properties[name] = command

    def replay(self) -> list[bytes]:
        """The commands that rebuild the scene in a fresh browser viewer, in an order it accepts.

        A node's delete comes first, then its object, its properties and its transform, then its children
        (so the properties of ``P/<object>`` follow the object set at ``P``); the animation comes last,
        when every object it moves exists.
        """
        out = []
        stack = [self._root]
        while stack:
            node = stack.pop()
            out.extend(c for c in (node.cleared, node.object) if c is not None)
            out.extend(node.properties.values())
            if node.transform is not None:
                out.append(node.transform)
            stack.extend(reversed(node.children.values()))
        if self._animation is not None:
            out.append(self._animation)
        return out

    def static_html(self) -> str:
        """The scene as one self-contained HTML page (meshcat's viewer inlined, about 1 MB), replayed in order."""
        commands = json.dumps([base64.b64encode(c).decode() for c in self.replay()])
        return STATIC_PAGE.format(bundle=BUNDLE.read_text(encoding="utf-8"), commands=commands)

    def _find(self, parts) -> _Node:
        node = self._root
        for p in parts:
            node = node.children.setdefault(p, _Node())
        return node


STATIC_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>rcm_edu 3-D view</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{bundle}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const command of {commands}) {{
  viewer.handle_command_bytearray(Uint8Array.from(atob(command), c => c.charCodeAt(0)));
}}
</script>
</body>
</html>
"""


class ViewerWidget(anywidget.AnyWidget):
    """meshcat's browser viewer as a widget, fed by :meth:`send_commands`; keeps the scene in a :class:`SceneTree`.

    ``height`` is the view's height in CSS pixels (its width follows the output area).

    Notes
    -----
    A page asks the kernel for the bundle and the scene with widget messages, which the kernel reads between
    cells: a view first rendered while a cell runs (a widget made and shown in a cell that then loops over
    ``show``) fills in when that cell ends, with the scene as it is then. A view rendered when the page already
    has the scene (a second view, the same output shown again) starts at once, from the page's copy.
    """

    _esm = Path(__file__).with_name("viewer_widget.js")
    height = traitlets.Int(420).tag(sync=True)
    meshcat_version = traitlets.Unicode(metadata.version("meshcat")).tag(sync=True)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tree = SceneTree()
        self._seq = itertools.count()
        self.on_msg(self._on_page_message)

    def send_commands(self, commands: list[tuple[str, str, bytes]]) -> None:
        """Record ``(kind, path, msgpack bytes)`` commands in the tree and send them to every page, one message.

        A command the tree refuses (:meth:`SceneTree.apply`) raises after those before it are recorded and sent:
        the pages and the tree stay the same.
        """
        applied = []
        try:
            for kind, path, command in commands:
                self.tree.apply(kind, path, command)
                applied.append(command)
        finally:
            if applied:
                self.send({"kind": "commands", "seq": next(self._seq)}, buffers=applied)

    def __repr__(self) -> str:
        return PLAIN_TEXT

    def _on_page_message(self, _widget, content, _buffers) -> None:
        kind = content.get("kind") if isinstance(content, dict) else None
        if kind == "bundle":
            self.send({"kind": "bundle"}, buffers=[BUNDLE.read_bytes()])
        elif kind == "ready" and isinstance(content.get("client"), str):
            self.send({"kind": "scene", "to": content["client"], "seq": next(self._seq)}, buffers=self.tree.replay())


class WidgetTransport:
    """A viewer's transport in widget mode: a :class:`ViewerWidget`, and the window meshcat-python sends to.

    Inside :meth:`batch`, commands are collected and go to the pages as one message at its end. A widget has
    no port, URL or server (those are None) and no server to lose (:attr:`offline` is "").
    """

    port = port_note = url = pid = None
    offline = ""

    def __init__(self):
        self.widget = ViewerWidget()
        self.window = self
        self._batch: list | None = None

    def send(self, command) -> None:
        """Take one of meshcat-python's commands (the window's side)."""
        data = command.lower()
        item = (data["type"], data["path"], umsgpack.packb(data))
        if self._batch is not None:
            self._batch.append(item)
        else:
            self.widget.send_commands([item])

    @contextlib.contextmanager
    def batch(self):
        """A context in which the commands sent are collected and sent as one message at its end."""
        if self._batch is not None:  # already inside one: it sends
            yield
            return
        self._batch = []
        try:
            yield
        finally:
            batch, self._batch = self._batch, None
            self.widget.send_commands(batch)

    def get_scene(self) -> str:
        """The scene as one HTML page (meshcat-python's ``static_html`` reads it from its window)."""
        return self.widget.tree.static_html()

    def static_by_default(self) -> bool:
        """A widget is live wherever the notebook runs: a cell shows it, not a snapshot."""
        return False

    def live_cell(self, height: int) -> ViewerWidget:
        """The widget, ``height`` px high."""
        self.widget.height = height
        return self.widget

    def close(self) -> None:
        """Close the widget (and so its views)."""
        self.widget.close()
