"""Part-spec schema (one YAML file per object), validated with pydantic.

Coordinates of selectors are either `normalized` (0..1 along each axis of the mesh's
axis-aligned bounds — the same numbers fit the YCB-Video model frame and the BOP ycbv frame,
which differ by a translation) or `object` (metres in the object frame, after `scale`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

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
    """Points with coordinate `axis` below and/or above a value."""

    axis: Literal["x", "y", "z"]
    below: float | None = None
    above: float | None = None

    @model_validator(mode="after")
    def _one_bound(self) -> HalfSpace:
        if self.below is None and self.above is None:
            raise ValueError("halfspace needs `below` or `above`")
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

    Exactly one of: a region (`box` and/or `halfspace`, optionally filtered by `hull_depth`),
    `mesh` (a separate part mesh: faces within `mesh_tolerance` metres of its surface), or
    `rest` (every face no other part selects).
    """

    coords: Literal["normalized", "object"] = "normalized"
    box: Box | None = None
    halfspace: HalfSpace | None = None
    hull_depth: HullDepth | None = None
    mesh: str | None = None
    mesh_tolerance: float = Field(0.002, gt=0)
    rest: bool = False

    @model_validator(mode="after")
    def _one_kind(self) -> Selector:
        region = self.box is not None or self.halfspace is not None or self.hull_depth is not None
        kinds = int(region) + int(self.mesh is not None) + int(self.rest)
        if kinds != 1:
            raise ValueError("give exactly one of: box/halfspace/hull_depth, mesh, rest")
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
        for t in self.transforms:
            if len(t) != 16:
                raise ValueError("each discrete symmetry transform must have 16 numbers")
        return self


class Physics(_Strict):
    mass: float = Field(0.1, gt=0, description="kg")
    friction: float = Field(0.8, ge=0, description="lateral friction coefficient")
    restitution: float = Field(0.1, ge=0, le=1)


Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f\x7f]+$")]


class PartSpec(_Strict):
    name: Name
    id: int = Field(ge=1, description="part id, unique within the object")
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


class ObjectSpec(_Strict):
    name: Name
    id: int = Field(ge=1, description="object (category) id, unique across specs")
    mesh: list[str] = Field(min_length=1, description="candidate mesh paths, first found wins")
    scale: float = Field(1.0, gt=0, description="mesh units -> metres")
    symmetry: Symmetry = Symmetry()
    physics: Physics = Physics()
    description: str = ""
    parts: list[PartSpec] = Field(min_length=1)

    @field_validator("mesh", mode="before")
    @classmethod
    def _mesh_list(cls, v: object) -> object:
        return [v] if isinstance(v, str) else v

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
