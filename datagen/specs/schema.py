"""Part-spec schema (one YAML file per object), validated with pydantic.

Coordinates of selectors are either `normalized` (0..1 along each axis of the mesh's
axis-aligned bounds — the same numbers fit the YCB-Video model frame and the BOP ycbv frame,
which differ by a translation) or `object` (metres in the object frame, after `scale`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    ValidationError,
    field_validator,
    model_validator,
)

from datagen.errors import InputError, validation_line
from datagen.limits import MAX_NAME
from datagen.paths import read_yaml
from datagen.specs.affordances import affordance_ids

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Box(_Strict):
    """Axis-aligned box; `null` in a bound leaves that side open."""

    min: tuple[float | None, float | None, float | None] = (None, None, None)
    max: tuple[float | None, float | None, float | None] = (None, None, None)


class HalfSpace(_Strict):
    """Points whose coordinate along `axis` (x, y, z) or along any `direction` (a vector,
    normalised) lies below and/or above a value."""

    axis: Literal["x", "y", "z"] | None = None
    direction: Vec3 | None = None
    below: float | None = None
    above: float | None = None

    @model_validator(mode="after")
    def _one_bound(self) -> HalfSpace:
        if self.below is None and self.above is None:
            raise ValueError("halfspace needs `below` or `above`")
        if (self.axis is None) == (self.direction is None):
            raise ValueError("halfspace needs exactly one of `axis` and `direction`")
        if self.direction is not None and not any(self.direction):
            raise ValueError("halfspace direction must not be zero")
        return self


class OrientedBox(_Strict):
    """A box in any orientation: its `center`, `half` extents along its own axes, which are
    the object's axes rotated by `rotation_deg` (extrinsic x-y-z Euler angles)."""

    center: Vec3
    half: Vec3
    rotation_deg: Vec3 = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _positive(self) -> OrientedBox:
        if min(self.half) <= 0:
            raise ValueError("obox half extents must be positive")
        return self


class Cylinder(_Strict):
    """Points by their distance from an axis (the line through `point` along `axis`) and
    their height along it: `radius: [min, max]`, `height: [min, max]`, `null` = open."""

    axis: Vec3
    point: Vec3 = (0.0, 0.0, 0.0)
    radius: tuple[float | None, float | None] = (None, None)
    height: tuple[float | None, float | None] = (None, None)

    @model_validator(mode="after")
    def _axis(self) -> Cylinder:
        if not any(self.axis):
            raise ValueError("cylinder axis must not be zero")
        if self.radius == (None, None) and self.height == (None, None):
            raise ValueError("cylinder needs a radius or a height bound")
        return self


class HullDepth(_Strict):
    """Distance (metres) of a face centroid inside a convex hull: that of the faces which no
    part without `hull_depth` selects (so a mug's handle does not count).

    Separates the inside of containers (bowl, mug, pitcher interiors lie deeper than the wall
    thickness) from their outside (on the hull).
    """

    min: float = 0.0
    max: float | None = None


class Selector(_Strict):
    """Which faces of the object mesh belong to a part (by face centroid).

    Exactly one of: a region (`box`, `halfspace`, `obox`, `cylinder`, all that are given
    must hold, optionally filtered by `hull_depth`), `mesh` (a separate part mesh: faces
    within `mesh_tolerance` metres of its surface), or `rest` (every face no other part
    selects). Coordinates: `normalized` (0..1 along each axis of the mesh's bounds),
    `object` (metres in the object frame) or `centered` (metres from the centre of the
    mesh's bounds: the same numbers fit the YCB-Video model frame and the BOP ycbv frame,
    which differ by that translation). Directions, oriented boxes and cylinders are metric:
    they need `object` or `centered`.
    """

    coords: Literal["normalized", "object", "centered"] = "normalized"
    box: Box | None = None
    halfspace: HalfSpace | None = None
    obox: OrientedBox | None = None
    cylinder: Cylinder | None = None
    #: a point the face's normal points towards (n . (point - centroid) > 0): with a point
    #: on a container's axis at rim height, the faces of its inside (inner walls, inner
    #: bottom) and not those of its outside
    facing: Vec3 | None = None
    hull_depth: HullDepth | None = None
    mesh: str | None = None
    mesh_tolerance: float = Field(0.002, gt=0)
    rest: bool = False

    @model_validator(mode="after")
    def _one_kind(self) -> Selector:
        region = any(x is not None for x in (self.box, self.halfspace, self.obox,
                                              self.cylinder, self.facing, self.hull_depth))
        kinds = int(region) + int(self.mesh is not None) + int(self.rest)
        if kinds != 1:
            raise ValueError("give exactly one of: box/halfspace/obox/cylinder/facing/"
                             "hull_depth, mesh, rest")
        metric = self.obox is not None or self.cylinder is not None or \
            self.facing is not None or \
            (self.halfspace is not None and self.halfspace.direction is not None)
        if metric and self.coords == "normalized":
            raise ValueError("direction, obox, cylinder and facing are metric: use coords: "
                             "object or centered")
        return self


class Symmetry(_Strict):
    """Object symmetry (as BOP models_info): discrete 4x4 transforms or a continuous axis."""

    type: Literal["none", "discrete", "continuous"] = "none"
    transforms: list[list[float]] = Field(default_factory=list)  # flattened row-major 4x4, mm
    axis: Vec3 | None = None
    offset: Vec3 = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _consistent(self) -> Symmetry:
        if self.type == "continuous" and self.axis is None:
            raise ValueError("continuous symmetry needs `axis`")
        if self.type == "discrete" and not self.transforms:
            raise ValueError("discrete symmetry needs `transforms` (flattened 4x4 lists)")
        import numpy as np

        from datagen.geometry.se3 import check_pose

        for t in self.transforms:
            if len(t) != 16:
                raise ValueError("each discrete symmetry transform must have 16 numbers")
            problem = check_pose(np.asarray(t, np.float64).reshape(4, 4), 1e-3)
            if problem is not None:  # (a mapping of the object onto itself is rigid)
                raise ValueError(f"symmetry transform: {problem}")
        return self


class MaterialSpec(_Strict):
    """How the object looks where its mesh has no texture image: a base colour (display
    RGB 0..1; parts may name their own `color`), a roughness 0 (glossy) .. 1 (matte) and a
    specular level (0.04 plastic or paper, 0.3-0.5 metal)."""

    color: Vec3 | None = None
    roughness: float = Field(0.6, ge=0, le=1)
    specular: float = Field(0.04, ge=0, le=1)

    @field_validator("color")
    @classmethod
    def _unit(cls, v: Vec3 | None) -> Vec3 | None:
        if v is not None and not all(0 <= c <= 1 for c in v):
            raise ValueError("material.color: RGB values in 0..1")
        return v


class Physics(_Strict):
    mass: float = Field(0.1, gt=0, description="kg")
    friction: float = Field(0.8, ge=0, description="lateral friction coefficient")
    restitution: float = Field(0.1, ge=0, le=1)


AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
        "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}


class Upright(_Strict):
    """How people set the object down (render's `placement`): standing on its base with
    `up` (an axis of the object frame, "+x" .. "-z", or a vector) pointing up. The base is
    the end opposite `up`, as the object rests on a table: of the stable poses of its
    convex hull, the one whose up is nearest `up` (a scan's uneven bottom rests as it
    would). Without it, render stands the object in the tallest of its likely stable
    poses (datagen.scene.placement)."""

    up: Literal["+x", "-x", "+y", "-y", "+z", "-z"] | Vec3

    @field_validator("up")
    @classmethod
    def _nonzero(cls, v: str | Vec3) -> str | Vec3:
        if not isinstance(v, str) and not any(v):
            raise ValueError("upright.up must not be zero")
        return v

    @property
    def vector(self) -> tuple[float, float, float]:
        """`up` as a unit vector in the object frame."""
        v = AXES[self.up] if isinstance(self.up, str) else self.up
        norm = sum(c * c for c in v) ** 0.5
        return (v[0] / norm, v[1] / norm, v[2] / norm)


Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f\x7f]+$")]


class PartSpec(_Strict):
    name: Name
    id: StrictInt = Field(ge=1, le=999, description="part id, unique within the object "
                          "(part_label images hold 1000 x instance + part id)")
    affordance: str
    select: Selector
    rotation_deg: Vec3 | None = None  # R_obj_part as extrinsic xyz Euler angles
    color: Vec3 | None = None  # RGB 0..1 for shipped procedural meshes

    @field_validator("affordance")
    @classmethod
    def _known_affordance(cls, v: str) -> str:
        known = affordance_ids()
        if v not in known:
            raise ValueError(f"unknown affordance {v!r}; known: {', '.join(known)}")
        return v

    @field_validator("select", mode="before")
    @classmethod
    def _rest_shorthand(cls, v: object) -> object:
        return {"rest": True} if v == "rest" else v

    @property
    def affordance_id(self) -> int:
        return affordance_ids()[self.affordance]


class MeshRef(_Strict):
    """A candidate mesh: its path and, for a mesh in another frame than the object's (a
    pybullet YCB mesh for a YCB-Video spec), `T_obj_mesh`: 16 numbers, row-major, mapping
    mesh coordinates (metres, after `scale`) into the object frame."""

    path: str = Field(min_length=1)
    T_obj_mesh: tuple[float, ...] | None = None

    @field_validator("T_obj_mesh")
    @classmethod
    def _rigid(cls, v: tuple[float, ...] | None) -> tuple[float, ...] | None:
        if v is None:
            return v
        if len(v) != 16:
            raise ValueError("T_obj_mesh needs 16 numbers (a row-major 4x4)")
        import numpy as np

        from datagen.geometry.se3 import check_pose

        problem = check_pose(np.asarray(v).reshape(4, 4), 1e-3)
        if problem is not None:
            raise ValueError(f"T_obj_mesh: {problem}")
        return v


class ObjectSpec(_Strict):
    name: Name
    #: (at most BOP's 6 digits, obj_NNNNNN; an integer, not `true` or "101")
    id: StrictInt = Field(ge=1, le=999_999, description="object (category) id, unique across "
                          "specs")
    mesh: list[MeshRef] = Field(min_length=1, description="candidate meshes, first found wins")
    scale: float = Field(1.0, gt=0, description="mesh units -> metres")
    symmetry: Symmetry = Symmetry()
    physics: Physics = Physics()
    material: MaterialSpec = MaterialSpec()
    upright: Upright | None = None  # how it stands on a table; None: render decides
    description: str = ""
    #: what people call it, for referring expressions (`datagen refer`); the first is the
    #: one used most; default: the name without its number prefix, underscores as spaces
    names: list[str] = Field(default_factory=list)
    parts: list[PartSpec] = Field(min_length=1)

    @field_validator("names")
    @classmethod
    def _plain_names(cls, v: list[str]) -> list[str]:
        for n in v:
            if not n or len(n) > 60 or not all(c.isalnum() or c in " -'" for c in n):
                raise ValueError(f"names: {n!r} must be 1-60 letters, digits, spaces, - or '")
        return v

    def spoken_names(self) -> list[str]:
        """`names`, or the name made readable ("035_power_drill" -> "power drill")."""
        if self.names:
            return [n.lower() for n in self.names]
        base = self.name.split("_", 1)[1] if self.name[:3].isdigit() and "_" in self.name \
            else self.name
        return [base.replace("_", " ").lower()]

    @field_validator("mesh", mode="before")
    @classmethod
    def _mesh_list(cls, v: object) -> object:
        items = [v] if isinstance(v, (str, dict)) else v
        if isinstance(items, list):
            return [{"path": x} if isinstance(x, str) else x for x in items]
        return items

    @model_validator(mode="after")
    def _unique_parts(self) -> ObjectSpec:
        for attr in ("name", "id"):
            seen: set = set()
            for p in self.parts:
                key = getattr(p, attr)
                if key in seen:
                    raise ValueError(f"duplicate part {attr} {key!r}")
                seen.add(key)
        if sum(p.select.rest for p in self.parts) > 1:
            raise ValueError("at most one part may use `select: rest`")
        return self


def read_spec(path: Path) -> ObjectSpec:
    """Parse and validate one spec file; InputError names the file, key and problem."""
    path = Path(path)
    raw = read_yaml(path, "spec file")
    if not isinstance(raw, dict):
        raise InputError("spec must be a YAML mapping", path)
    try:
        return ObjectSpec.model_validate(raw)
    except ValidationError as e:
        raise InputError(validation_line(e, "key "), path) from None
