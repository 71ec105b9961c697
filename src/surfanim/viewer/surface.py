"""The character's surface on the page: its texture or vertex colours, streamed at frame rate.

viser's streaming mesh (``add_mesh_simple``, updated in place) carries positions and one
colour only, and its textured mesh (``add_mesh_trimesh``, a GLB) cannot be updated in place:
each frame would resend the texture. So the surface is a streaming mesh whose appearance a
small script on the page adds to the three.js object viser built: a ``uv`` attribute and the
texture (which travels once, as a hidden viser image whose loaded texture the script borrows),
or a ``color`` attribute. Positions keep streaming as before; the script only checks, once per
animation frame, that the attributes and material are still in place (viser reallocates the
geometry when the vertex count changes).

A texture addresses face corners (``uv_faces`` may index ``uv`` apart from ``faces``), and a GPU
vertex has one uv, so vertices are split where one position meets different uv (a seam):
:func:`~surfanim.data.geometry.split_seams` builds the split once; every frame is then one gather,
``vertices[appearance.vertex_index]``.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass

import numpy as np

from surfanim.data.colors import PLAIN_COLOR, srgb_to_linear
from surfanim.data.geometry import split_seams

__all__ = ["Appearance", "Surface", "appearance_of", "split_seams"]


@dataclass(frozen=True)
class Appearance:
    """How a 4D video surface looks on the GPU: the split vertices and what they carry.

    Attributes
    ----------
    vertex_index : (V',) int64 or None
        Position of each GPU vertex; None: the positions as they are (no seam split).
    faces : (T, 3) uint32
        Triangles over the GPU vertices.
    uv : (V', 2) float32 or None
        Texture coordinates (OpenGL convention, origin bottom-left), with ``texture``.
    texture : (H, W, 3|4) uint8 or None
        The image ``uv`` addresses.
    colors : (V', 3) float32 or None
        Linear vertex colours, when there is no texture.
    """

    vertex_index: np.ndarray | None
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | None = None

    @property
    def kind(self) -> str:
        """``"texture"``, ``"colors"`` or ``"plain"``."""
        return "texture" if self.texture is not None else "colors" if self.colors is not None else "plain"

    def gather(self, vertices: np.ndarray) -> np.ndarray:
        """One frame's positions on the GPU vertices.

        Parameters
        ----------
        vertices : (V, 3) float
            The frame, in the sequence's own vertex order.

        Returns
        -------
        (V', 3) float32
        """
        v = np.asarray(vertices, np.float32)
        return v if self.vertex_index is None else v[self.vertex_index]


def appearance_of(seq, *, faces: np.ndarray | None = None) -> Appearance:
    """The appearance of a 4D video sequence: its texture, else its vertex colours, else plain.

    Parameters
    ----------
    seq : MeshSequence
        A sequence of consistent topology (its ``uv``, ``uv_faces``, ``texture``, ``colors``
        are read).
    faces : (T, 3) int, optional
        The connectivity to show (default ``seq.faces``); the texture and colours are kept only
        when it is the sequence's own.

    Returns
    -------
    Appearance
    """
    faces = seq.faces if faces is None else np.asarray(faces)
    own = faces.shape == seq.faces.shape and np.array_equal(faces, seq.faces)
    if own and seq.texture is not None and seq.uv is not None:
        if seq.uv_faces is None:  # uv per vertex: no seam to split
            return Appearance(None, faces.astype(np.uint32), uv=np.asarray(seq.uv, np.float32), texture=seq.texture)
        index, uv, split = split_seams(faces, seq.uv_faces, seq.uv)
        return Appearance(index, split, uv=uv, texture=seq.texture)
    if own and seq.colors is not None:
        return Appearance(None, faces.astype(np.uint32), colors=srgb_to_linear(seq.colors))
    return Appearance(None, faces.astype(np.uint32))


# Runs once per page (per surface it registers that surface): on every animation frame, for
# each registered scene node, give viser's mesh the uv or colour attribute and a material that
# uses it, when it lacks them (first render, a reallocated geometry, a remounted material).
# window.__surfanimShown[node] says what was applied, for the tests.
_SURFACE_JS = """
const S=window.__surfanimSurfaces=window.__surfanimSurfaces||{}; S[__NODE__]=__DATA__;
if(!window.__surfanimSurfaceLoop){window.__surfanimSurfaceLoop=1; window.__surfanimShown={};
 const dec=(b)=>{const s=atob(b),u=new Uint8Array(s.length);for(let i=0;i<s.length;i++)u[i]=s.charCodeAt(i);return new Float32Array(u.buffer);};
 const mesh=(g)=>{let m=null; if(g)g.traverse(o=>{if(!m&&o.isMesh)m=o;}); return m;};
 const put=(geo,name,d,key,size)=>{const pos=geo.attributes.position; if(!d[key+'A'])d[key+'A']=dec(d[key]);
   const a=geo.attributes[name]; if(d[key+'A'].length!==pos.count*size)return false;
   if(!a||a.count!==pos.count)geo.setAttribute(name,new pos.constructor(d[key+'A'],size)); return true;};
 const tick=()=>{const M=window.__viserMutable;
  if(M)for(const [node,d] of Object.entries(S)){const m=mesh(M.nodeRefFromName[node]);
   if(!m||!m.geometry.attributes.position)continue; const mat=m.material;
   if(d.uv){const t=(mesh(M.nodeRefFromName[d.texture])||{material:{}}).material.map;
     if(t&&put(m.geometry,'uv',d,'uv',2)&&mat.map!==t){t.colorSpace='srgb'; t.needsUpdate=true;
       mat.map=t; mat.color.setRGB(1,1,1); mat.needsUpdate=true; window.__surfanimShown[node]='texture';}}
   else if(d.colors&&put(m.geometry,'color',d,'colors',3)&&!mat.vertexColors){
     mat.vertexColors=true; mat.color.setRGB(1,1,1); mat.needsUpdate=true; window.__surfanimShown[node]='colors';}}
  requestAnimationFrame(tick);};
 requestAnimationFrame(tick);}
"""


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, np.float32).tobytes()).decode("ascii")


class Surface:
    """A streaming surface in a viser scene, shown with its appearance.

    Parameters
    ----------
    server : viser.ViserServer
        The server whose scene gets the surface.
    name : str
        Scene node name (``"/character"``).
    vertices : (V, 3) float
        The first frame, in the sequence's own vertex order.
    appearance : Appearance
        Faces, split and appearance (:func:`appearance_of`).
    color : (3,) int
        RGB 0-255 of a plain surface.

    Attributes
    ----------
    mesh : MeshHandle
        viser's handle of the streaming mesh.
    """

    def __init__(self, server, name: str, vertices: np.ndarray, appearance: Appearance, *, color=PLAIN_COLOR):
        self.appearance = appearance
        data: dict[str, str] = {}
        if appearance.kind == "texture":
            assert appearance.texture is not None and appearance.uv is not None
            tex = np.asarray(appearance.texture)
            # Hidden: only its loaded texture is used. JPEG: a 1536 px texture is ~0.4 MB
            # instead of several as PNG, sent once per page.
            server.scene.add_image(
                f"{name}_texture", tex[..., :3], 1.0, 1.0, format="jpeg", jpeg_quality=90, visible=False
            )
            data = {"uv": _b64(appearance.uv), "texture": f"{name}_texture"}
        elif appearance.kind == "colors":
            assert appearance.colors is not None
            data = {"colors": _b64(appearance.colors)}
        # A textured or coloured surface starts white so the appearance is not tinted.
        start = (255, 255, 255) if data else tuple(color)
        self.mesh = server.scene.add_mesh_simple(
            name, vertices=appearance.gather(vertices), faces=appearance.faces, color=start
        )
        if data:
            js = _SURFACE_JS.replace("__NODE__", json.dumps(name)).replace("__DATA__", json.dumps(data))
            server.gui.add_html(
                '<img src="data:," style="display:none" onerror="' + js.replace("\n", " ").replace('"', "&quot;") + '">'
            )

    def update(self, vertices: np.ndarray) -> None:
        """Send one frame (viser updates the page's vertex buffer in place).

        Parameters
        ----------
        vertices : (V, 3) float
            The frame, in the sequence's own vertex order.
        """
        self.mesh.vertices = self.appearance.gather(vertices)
