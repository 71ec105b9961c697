# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.parametric.build import build_parametric_graph as build_parametric_graph
from surfanim.parametric.build import read_layout as read_layout
from surfanim.parametric.commands import Direction as Direction
from surfanim.parametric.commands import EnterSpace as EnterSpace
from surfanim.parametric.commands import Jump as Jump
from surfanim.parametric.commands import SetParameter as SetParameter
from surfanim.parametric.commands import Speed as Speed
from surfanim.parametric.commands import Stop as Stop
from surfanim.parametric.commands import decode_command as decode_command
from surfanim.parametric.controller import Controller as Controller
from surfanim.parametric.controller import Roles as Roles
from surfanim.parametric.controller import Status as Status
from surfanim.parametric.controller import run_script as run_script
from surfanim.parametric.graph import ParametricGraph as ParametricGraph
from surfanim.parametric.script import check_script as check_script
from surfanim.parametric.script import read_script as read_script
from surfanim.parametric.space import Space as Space
from surfanim.parametric.space import SpaceSpec as SpaceSpec
from surfanim.parametric.space import build_space as build_space

__all__ = [
    "Controller",
    "Direction",
    "EnterSpace",
    "Jump",
    "ParametricGraph",
    "Roles",
    "SetParameter",
    "Space",
    "SpaceSpec",
    "Speed",
    "Status",
    "Stop",
    "build_parametric_graph",
    "build_space",
    "check_script",
    "decode_command",
    "read_layout",
    "read_script",
    "run_script",
]
