"""Self-contained HTML pages for a recorded meshcat scene.

A page holds meshcat's viewer bundle (``meshcat/viewer/dist/main.min.js``, about
0.85 MB) inline and the scene as base64-encoded msgpack commands, which a small
script decodes and hands to ``viewer.handle_command_bytearray`` *in order*.  (meshcat's
own ``static_html`` wraps each command in ``fetch("data:...")``; those promises may
settle in any order, so a transform could arrive before its object.)

Nothing in the page refers to another file (no ``src``/``href``), so it replays
offline.  :func:`remote_urls` lists the ``http(s)://`` strings a page contains other
than the XML namespace URIs the bundle passes to ``createElementNS`` (which name a
namespace and are never requested); :func:`~stratopt.viz.meshcat_scene.export_html`
refuses to write a page for which it is not empty.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

__all__ = ["viewer_bundle", "page_html", "remote_urls", "NAMESPACE_URIS"]

#: ``http(s)`` strings in meshcat's bundle that are XML namespace names, not resources.
NAMESPACE_URIS: frozenset[str] = frozenset({
    "http://www.w3.org/1999/xhtml",
    "http://www.w3.org/2000/svg",
    "http://www.w3.org/1998/Math/MathML",
})

# base64 has no ':' so a match never starts inside an encoded command
_URL = re.compile(r"""https?://[^\s"'`<>)\\]+""", re.IGNORECASE)


@lru_cache(maxsize=1)
def viewer_bundle() -> str:
    """The JavaScript of meshcat's viewer, as shipped with the installed meshcat."""
    import meshcat

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#stratopt-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 9px;
  background: rgba(255, 255, 255, 0.8); border-radius: 4px; font-size: 11px;
  line-height: 1.4; color: #222; pointer-events: none; max-width: 60vw; }}
#stratopt-legend .dot {{ display: inline-block; width: 10px; height: 10px;
  border-radius: 5px; margin-right: 4px; vertical-align: -1px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{legend}
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]);
    var bytes = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) {{ bytes[j] = s.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def page_html(commands: Iterable[bytes], title: str = "meshcat", legend_html: str = "") -> str:
    """A self-contained HTML page that replays ``commands`` in meshcat's viewer.

    Parameters
    ----------
    commands : iterable of bytes
        msgpack-encoded meshcat commands (``set_object``, ``set_transform``,
        ``set_property``, ``set_animation``, ``delete``), applied in this order.
    title : str
        Page title (escaped).
    legend_html : str
        Trusted HTML shown in a box at the bottom left (the caller escapes any text).

    Returns
    -------
    str
        The page; it needs no server and fetches nothing.
    """
    lines = ",\n".join(f'    "{base64.b64encode(c).decode("ascii")}"' for c in commands)
    legend = f'<div id="stratopt-legend">{legend_html}</div>' if legend_html else ""
    return _TEMPLATE.format(title=html.escape(title), legend=legend, bundle=viewer_bundle(), commands=lines)


def remote_urls(page: str) -> list[str]:
    """The ``http(s)://`` URLs in ``page`` other than :data:`NAMESPACE_URIS`, sorted, unique.

    A static check: an empty list means the page spells out no web address other
    than namespace names (the browser test then shows it renders with no network).
    """
    found = {m.group(0).rstrip(".,;") for m in _URL.finditer(page)}
    return sorted(u for u in found if u not in NAMESPACE_URIS)
