"""Map loaders: MovingAI ``.map``, ROS map_server YAML + PGM/PNG, and agvfleet's own grid YAML.

Every loader returns a :class:`~planner.grid.GridMap` or raises
:class:`~planner.errors.MapFormatError` naming the file and, where it applies,
the 1-based line. ``load_map(path)`` picks the loader from the file name and,
failing that, from the content.

Row conventions (each format keeps its own, so that its coordinates round-trip):

* MovingAI: row 0 is the file's first map line (y grows down the file), as the
  ``.scen`` files count it. Resolution 1 m, origin (0, 0, 0).
* ROS map_server: image row 0 is the top of the map (largest y); the loader
  flips it so that row 0 is the bottom, as ``nav_msgs/OccupancyGrid`` does.
* agvfleet grid YAML: the top line of a ``rows`` picture is the highest y,
  like a ROS image.

The agvfleet grid format, one YAML mapping::

    resolution: 0.5            # metres per cell, required
    origin: [0.0, 0.0, 0.0]    # x m, y m, yaw rad of the lower-left corner of cell (0, 0);
                               # optional, default [0, 0, 0]
    # either an ASCII picture ('.' free, '#' occupied, '?' unknown), top line = highest y:
    rows: |
      ..#.
      ..?.
    # or an extent and axis-aligned obstacle rectangles:
    size_m: [20.0, 10.0]       # width, height in metres; whole numbers of cells
    obstacles:                 # required with size_m (may be [])
      - [2.0, 1.0, 4.5, 3.0]   # x0, y0, x1, y1 in metres, map frame, x0 < x1, y0 < y1

Rectangle rasterisation: a cell is OCCUPIED when its square overlaps a
rectangle with positive area, so a rectangle thinner than a cell still blocks
the cells it lies in, while an edge that lies exactly on a cell boundary does
not spill into the next cell (within 1e-9 cell). Parts of a rectangle outside
the map are clipped; a rectangle wholly outside is an error, as is a
rectangle form with a non-zero origin yaw (the rectangles would not be
axis-aligned on the grid). Other top-level keys (a site's stations, say) are
left to their own readers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image, UnidentifiedImageError
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from planner.errors import MapFormatError
from planner.grid import FREE, OCCUPIED, UNKNOWN, GridMap
from planner.validation import one_line

__all__ = [
    "grid_from_ascii",
    "grid_from_rectangles",
    "load_grid_yaml",
    "load_map",
    "load_movingai_map",
    "load_ros_map",
]

MOVINGAI_FREE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")
ASCII_CELLS = {".": FREE, "#": OCCUPIED, "?": UNKNOWN}
# a rectangle edge this close (in cells) to a cell boundary counts as on it
_EDGE_TOLERANCE = 1e-9


# ---------------------------------------------------------------------------- dispatch
def load_map(path: str | Path) -> GridMap:
    """Load a map of any supported format: ``.map`` (MovingAI), ``.yaml``/``.yml``
    (ROS map_server when it names an ``image``, agvfleet grid when it has
    ``rows`` or ``size_m``); other names are recognised by their content.

    Example: ``grid = load_map("tests/data/movingai/arena.map")``.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in {".pgm", ".png", ".bmp", ".jpg", ".jpeg"}:
        _require_file(p)
        raise MapFormatError(p, "an image alone is not a map: load the map_server YAML that "
                                "names it (resolution, origin, thresholds)")
    text = _read_text(p)
    if suffix == ".map" or text.lstrip().startswith("type "):
        return _parse_movingai(p, text)
    doc = _YamlDoc.parse(p, text)
    if "image" in doc.data:
        return _ros_from_doc(doc)
    if "rows" in doc.data or "size_m" in doc.data:
        return _grid_from_doc(doc)
    raise MapFormatError(p, "unknown map format: expected a MovingAI map ('type octile' ...), "
                            "a map_server YAML (with 'image') or an agvfleet grid YAML "
                            "(with 'rows' or 'size_m')")


def _require_file(p: Path) -> None:
    if not p.exists():
        raise MapFormatError(p, "no such file")
    if not p.is_file():
        raise MapFormatError(p, "not a regular file")


def _read_text(p: Path) -> str:
    _require_file(p)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MapFormatError(p, f"not a text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise MapFormatError(p, f"cannot read: {exc.strerror or exc}") from None


# ---------------------------------------------------------------------------- MovingAI
def load_movingai_map(path: str | Path) -> GridMap:
    """A MovingAI ``.map``: ``type octile``, ``height H``, ``width W``, ``map``, then H rows
    of W characters (``.GS`` passable, ``@OTW`` blocked). Row 0 is the first map line.

    Text after the rows is ignored when a blank line separates it (``arena.map``
    carries a citation so); a row more than ``height`` is a dimension error.
    """
    p = Path(path)
    return _parse_movingai(p, _read_text(p))


def _parse_movingai(p: Path, text: str) -> GridMap:
    lines = text.splitlines()
    header: dict[str, int | str] = {}
    i = 0
    while True:
        if i >= len(lines):
            missing = [k for k in ("type", "height", "width") if k not in header]
            what = f"header lacks {', '.join(missing)}" if missing else "no 'map' line"
            raise MapFormatError(p, f"bad header: {what}", line=len(lines) or 1)
        words = lines[i].split()
        i += 1
        if not words:
            continue
        key = words[0].lower()
        if key == "map" and len(words) == 1:
            break
        if key not in {"type", "height", "width"} or len(words) != 2:
            raise MapFormatError(p, f"bad header line {lines[i - 1].strip()!r}: expected "
                                    "'type octile', 'height H', 'width W' then 'map'", line=i)
        if key in header:
            raise MapFormatError(p, f"bad header: {key} given twice", line=i)
        if key == "type":
            if words[1] != "octile":
                raise MapFormatError(p, f"bad header: type {words[1]!r} is not supported "
                                        "(only 'octile')", line=i)
            header[key] = words[1]
            continue
        try:
            value = int(words[1])
        except ValueError:
            raise MapFormatError(p, f"bad header: {key} {words[1]!r} is not an integer",
                                 line=i) from None
        if value <= 0:
            raise MapFormatError(p, f"bad header: {key} must be positive, got {value}", line=i)
        header[key] = value
    missing = [k for k in ("type", "height", "width") if k not in header]
    if missing:
        raise MapFormatError(p, f"bad header: {', '.join(missing)} missing before 'map'", line=i)
    height, width = int(header["height"]), int(header["width"])
    body = lines[i:i + height]
    if len(body) < height:
        raise MapFormatError(p, f"wrong dimensions: header says height {height} but the map "
                                f"ends after {len(body)} rows", line=len(lines))
    # after the rows: nothing, or a blank line and then anything (some maps carry a citation)
    after = lines[i + height:]
    if after and after[0].strip():
        raise MapFormatError(p, f"wrong dimensions: more than the {height} rows the header "
                                "says (separate trailing notes with a blank line)",
                             line=i + height + 1)
    blocked = np.zeros((height, width), dtype=bool)
    allowed = MOVINGAI_FREE | MOVINGAI_BLOCKED
    is_blocked = np.zeros(256, dtype=bool)
    is_blocked[[ord(ch) for ch in MOVINGAI_BLOCKED]] = True
    for y, row in enumerate(body):
        line_no = i + y + 1
        if len(row) != width:
            raise MapFormatError(p, f"wrong dimensions: row {y} has {len(row)} characters, "
                                    f"header says width {width}", line=line_no)
        if not set(row) <= allowed:
            x = next(k for k, ch in enumerate(row) if ch not in allowed)
            raise MapFormatError(p, f"unknown character {row[x]!r} at column {x + 1} "
                                    "(passable: . G S, blocked: @ O T W)", line=line_no)
        blocked[y] = is_blocked[np.frombuffer(row.encode("ascii"), dtype=np.uint8)]
    return GridMap.from_blocked(blocked, resolution=1.0, name=p.name)


# ---------------------------------------------------------------------------- YAML helper
_ModelT = TypeVar("_ModelT", bound=BaseModel)


class _YamlDoc:
    """A parsed top-level YAML mapping plus the 1-based line of each key and list item."""

    def __init__(self, path: Path, data: dict[str, Any], key_lines: dict[str, int],
                 item_lines: dict[str, list[int]], block_first_line: dict[str, int]) -> None:
        self.path = path
        self.data = data
        self.key_lines = key_lines
        self.item_lines = item_lines
        self.block_first_line = block_first_line

    @classmethod
    def parse(cls, p: Path, text: str) -> _YamlDoc:
        try:
            root = yaml.compose(text, Loader=yaml.SafeLoader)
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise MapFormatError(p, f"bad YAML: {problem}",
                                 line=mark.line + 1 if mark is not None else None) from None
        if not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
            raise MapFormatError(p, "bad YAML: the top level must be a mapping of keys", line=1)
        key_lines: dict[str, int] = {}
        item_lines: dict[str, list[int]] = {}
        block_first_line: dict[str, int] = {}
        for key_node, value_node in root.value:
            key = str(key_node.value)
            if key in key_lines:
                raise MapFormatError(p, f"bad YAML: key {key!r} given twice",
                                     line=key_node.start_mark.line + 1)
            key_lines[key] = key_node.start_mark.line + 1
            if isinstance(value_node, yaml.SequenceNode):
                item_lines[key] = [n.start_mark.line + 1 for n in value_node.value]
            elif isinstance(value_node, yaml.ScalarNode) and value_node.style in {"|", ">"}:
                # a block scalar's text starts on the line after its indicator
                block_first_line[key] = value_node.start_mark.line + 2
        return cls(p, {str(k): v for k, v in data.items()}, key_lines, item_lines,
                   block_first_line)

    def line_of(self, key: str, item: int | None = None) -> int | None:
        if item is not None and key in self.item_lines and item < len(self.item_lines[key]):
            return self.item_lines[key][item]
        return self.key_lines.get(key)

    def validate(self, model: type[_ModelT]) -> _ModelT:
        try:
            return model.model_validate(self.data)
        except ValidationError as exc:
            loc = exc.errors()[0]["loc"]
            key = str(loc[0]) if loc else ""
            item = loc[1] if len(loc) > 1 and isinstance(loc[1], int) else None
            raise MapFormatError(self.path, one_line(exc, whole=""),
                                 line=self.line_of(key, item)) from None


class _Model(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True, strict=False)


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite")
    return value


class _Origin(_Model):
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    resolution: float = Field(gt=0)

    @field_validator("origin")
    @classmethod
    def _origin_finite(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        for value in v:
            _finite(value, "origin")
        return v

    @field_validator("resolution")
    @classmethod
    def _resolution_finite(cls, v: float) -> float:
        return _finite(v, "resolution")


# ---------------------------------------------------------------------------- ROS map_server
class _RosMapYaml(_Origin):
    image: str = Field(min_length=1)
    origin: tuple[float, float, float]
    negate: Literal[0, 1] = 0
    occupied_thresh: float = Field(ge=0.0, le=1.0)
    free_thresh: float = Field(ge=0.0, le=1.0)
    mode: Literal["trinary", "scale", "raw"] = "trinary"

    @field_validator("negate", mode="before")
    @classmethod
    def _negate_bool(cls, v: object) -> object:
        return int(v) if isinstance(v, bool) else v


def load_ros_map(path: str | Path) -> GridMap:
    """A ROS map_server map: the YAML (``image``, ``resolution``, ``origin``, ``negate``,
    ``occupied_thresh``, ``free_thresh``, optional ``mode``) and the PGM/PNG it names.

    Each pixel's lightness l in [0, 1] (the mean of its colour channels) gives the
    occupancy probability ``1 - l`` (``l`` with ``negate: 1``). Trinary mode (the
    default): above ``occupied_thresh`` is OCCUPIED, below ``free_thresh`` FREE,
    between UNKNOWN. Scale mode: the same, and a pixel that is not fully opaque is
    UNKNOWN (the graded costs between the thresholds have no place in a trinary grid
    and read as UNKNOWN). Raw mode: the 8-bit value is the occupancy in percent
    (above 100 means unknown) before the thresholds. Image row 0 is the top of the
    map; the grid's row 0 is its bottom.
    """
    p = Path(path)
    return _ros_from_doc(_YamlDoc.parse(p, _read_text(p)))


def _ros_from_doc(doc: _YamlDoc) -> GridMap:
    spec = doc.validate(_RosMapYaml)
    if spec.free_thresh > spec.occupied_thresh:
        raise MapFormatError(doc.path, f"free_thresh {spec.free_thresh} is above "
                                       f"occupied_thresh {spec.occupied_thresh}",
                             line=doc.line_of("free_thresh"))
    image_path = Path(spec.image)
    if not image_path.is_absolute():
        image_path = doc.path.parent / image_path
    line = doc.line_of("image")
    occupancy, opaque = _read_occupancy(doc.path, image_path, line, spec.negate == 1, spec.mode)
    cells = np.full(occupancy.shape, UNKNOWN, dtype=np.uint8)
    cells[occupancy > spec.occupied_thresh] = OCCUPIED
    cells[occupancy < spec.free_thresh] = FREE
    if opaque is not None:
        cells[~opaque] = UNKNOWN
    return GridMap(np.ascontiguousarray(cells[::-1]), resolution=spec.resolution,
                   origin=spec.origin, name=doc.path.name)


def _read_occupancy(yaml_path: Path, image_path: Path, line: int | None, negate: bool,
                    mode: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_] | None]:
    """Occupancy probability per pixel (image rows, top first) and, in scale mode, opacity."""
    name = image_path.name
    if not image_path.is_file():
        raise MapFormatError(yaml_path, f"image {name!r} does not exist beside the YAML "
                                        f"({image_path})", line=line)
    try:
        with Image.open(image_path) as im:
            im.load()
            img = im.copy()
    except UnidentifiedImageError:
        raise MapFormatError(yaml_path, f"image {name!r} is not an image Pillow can read",
                             line=line) from None
    except (OSError, ValueError, SyntaxError) as exc:
        # Pillow reports truncated or inconsistent data this way
        raise MapFormatError(yaml_path, f"image {name!r} does not match its header or is "
                                        f"damaged: {exc}", line=line) from None
    if img.width == 0 or img.height == 0:
        raise MapFormatError(yaml_path, f"image {name!r} is empty", line=line)
    if img.mode == "P":
        img = img.convert("RGBA")
    alpha: npt.NDArray[np.bool_] | None = None
    if img.mode in {"1", "L", "RGB"}:
        arr = np.asarray(img.convert("L") if img.mode == "1" else img, dtype=np.float64)
        scale = 255.0
    elif img.mode in {"LA", "RGBA"}:
        full = np.asarray(img, dtype=np.float64)
        arr, alpha = full[..., :-1], full[..., -1] >= 255.0
        scale = 255.0
    elif img.mode in {"I;16", "I;16B", "I;16L", "I"}:
        arr = np.asarray(img, dtype=np.float64)
        scale = 65535.0
    else:
        raise MapFormatError(yaml_path, f"image {name!r} has pixel mode {img.mode!r}; "
                                        "expected greyscale or RGB(A), 8 or 16 bit", line=line)
    if arr.ndim == 3:
        arr = arr.mean(axis=2)
    if arr.max(initial=0.0) > scale:
        raise MapFormatError(yaml_path, f"image {name!r} has pixel values above {scale:.0f}",
                             line=line)
    if mode == "raw":
        percent = arr if scale == 255.0 else np.round(arr / 257.0)
        occupancy = np.where(percent <= 100.0, percent / 100.0, np.nan)
        return occupancy, None        # NaN fails both thresholds: UNKNOWN
    lightness = arr / scale
    occupancy = lightness if negate else 1.0 - lightness
    return occupancy, (alpha if mode == "scale" else None)


# ---------------------------------------------------------------------------- agvfleet grid
class _GridYaml(_Origin):
    rows: str | list[str] | None = None
    size_m: tuple[float, float] | None = None
    obstacles: list[tuple[float, float, float, float]] | None = None
    unknown_is_obstacle: bool = True


def load_grid_yaml(path: str | Path) -> GridMap:
    """An agvfleet grid YAML (see the module docstring): an ASCII picture or rectangles."""
    p = Path(path)
    return _grid_from_doc(_YamlDoc.parse(p, _read_text(p)))


def _grid_from_doc(doc: _YamlDoc) -> GridMap:
    spec = doc.validate(_GridYaml)
    p = doc.path
    if (spec.rows is None) == (spec.size_m is None):
        raise MapFormatError(p, "give exactly one of 'rows' (an ASCII picture) or 'size_m' "
                                "(with 'obstacles')", line=doc.line_of("rows")
                             or doc.line_of("size_m"))
    if spec.rows is not None:
        if spec.obstacles is not None:
            raise MapFormatError(p, "'obstacles' go with 'size_m', not with 'rows'",
                                 line=doc.line_of("obstacles"))
        if isinstance(spec.rows, str):
            rows = spec.rows.splitlines()
            while rows and not rows[-1].strip():
                rows.pop()
            first = doc.block_first_line.get("rows")
            lines: list[int | None] = [first + k if first else doc.line_of("rows")
                                       for k in range(len(rows))]
        else:
            rows = list(spec.rows)
            lines = [doc.line_of("rows", k) for k in range(len(rows))]
        try:
            return grid_from_ascii(rows, resolution=spec.resolution, origin=spec.origin,
                                   name=p.name, unknown_is_obstacle=spec.unknown_is_obstacle)
        except _CellError as exc:
            raise MapFormatError(p, exc.message, line=lines[exc.row] if exc.row < len(lines)
                                 else doc.line_of("rows")) from None
        except ValueError as exc:
            raise MapFormatError(p, str(exc), line=doc.line_of("rows")) from None
    assert spec.size_m is not None
    if spec.obstacles is None:
        raise MapFormatError(p, "'size_m' needs an 'obstacles' list (it may be [])",
                             line=doc.line_of("size_m"))
    try:
        return grid_from_rectangles(spec.size_m, spec.obstacles, resolution=spec.resolution,
                                    origin=spec.origin, name=p.name,
                                    unknown_is_obstacle=spec.unknown_is_obstacle)
    except _CellError as exc:
        raise MapFormatError(p, exc.message, line=doc.line_of("obstacles", exc.row)) from None
    except ValueError as exc:
        raise MapFormatError(p, str(exc), line=doc.line_of("size_m")) from None


class _CellError(ValueError):
    """A problem with one row of a picture or one rectangle (index ``row``)."""

    def __init__(self, row: int, message: str) -> None:
        super().__init__(message)
        self.row = row
        self.message = message


def grid_from_ascii(rows: Sequence[str], *, resolution: float,
                    origin: tuple[float, float, float] = (0.0, 0.0, 0.0), name: str = "",
                    unknown_is_obstacle: bool = True) -> GridMap:
    """A grid from an ASCII picture: ``'.'`` free, ``'#'`` occupied, ``'?'`` unknown.

    ``rows[0]`` is the top line of the picture, i.e. the highest y (like a ROS
    image). Every row must have the same length. Raises ValueError.
    """
    if not rows:
        raise ValueError("wrong dimensions: the picture has no rows")
    width = len(rows[0])
    height = len(rows)
    cells = np.empty((height, width), dtype=np.uint8)
    for k, row in enumerate(rows):
        if len(row) != width:
            raise _CellError(k, f"wrong dimensions: picture row {k + 1} has {len(row)} "
                                f"characters, the first has {width}")
        bad = next((c for c, ch in enumerate(row) if ch not in ASCII_CELLS), None)
        if bad is not None:
            raise _CellError(k, f"unknown character {row[bad]!r} at column {bad + 1} of "
                                f"picture row {k + 1} (allowed: '.' free, '#' occupied, "
                                "'?' unknown)")
        cells[height - 1 - k] = [ASCII_CELLS[ch] for ch in row]
    if width == 0:
        raise ValueError("wrong dimensions: the picture rows are empty")
    return GridMap(cells, resolution=resolution, origin=origin, name=name,
                   unknown_is_obstacle=unknown_is_obstacle)


def _cells_along(extent_m: float, resolution: float, what: str) -> int:
    n = extent_m / resolution
    if not (math.isfinite(n) and n >= 1):
        raise ValueError(f"size_m: {what} {extent_m} m is less than one cell of {resolution} m")
    if abs(n - round(n)) > 1e-6:
        raise ValueError(f"size_m: {what} {extent_m} m is not a whole number of "
                         f"{resolution} m cells")
    return round(n)


def grid_from_rectangles(size_m: tuple[float, float],
                         obstacles: Sequence[Sequence[float]], *, resolution: float,
                         origin: tuple[float, float, float] = (0.0, 0.0, 0.0), name: str = "",
                         unknown_is_obstacle: bool = True) -> GridMap:
    """A free grid of ``size_m`` (width, height in metres) with obstacle rectangles.

    Each rectangle is ``(x0, y0, x1, y1)`` in map-frame metres (the frame of
    ``origin``), ``x0 < x1``, ``y0 < y1``. A cell is OCCUPIED when its square
    overlaps a rectangle with positive area; edges on a cell boundary do not
    spill over. Rectangles are clipped to the map; one wholly outside raises.
    The origin's yaw must be 0. Raises ValueError (naming the rectangle).
    """
    if origin[2] != 0.0 and obstacles:
        raise ValueError("obstacle rectangles need an origin yaw of 0 (they are axis-aligned "
                         "in the map frame)")
    width = _cells_along(float(size_m[0]), resolution, "width")
    height = _cells_along(float(size_m[1]), resolution, "height")
    blocked = np.zeros((height, width), dtype=bool)
    ox, oy = origin[0], origin[1]
    for k, rect in enumerate(obstacles):
        if len(rect) != 4 or not all(math.isfinite(float(v)) for v in rect):
            raise _CellError(k, f"obstacle {k}: expected four finite numbers [x0, y0, x1, y1]")
        x0, y0, x1, y1 = (float(v) for v in rect)
        if not (x0 < x1 and y0 < y1):
            raise _CellError(k, f"obstacle {k}: [{x0}, {y0}, {x1}, {y1}] needs x0 < x1 and "
                                "y0 < y1")
        # cell i covers [i, i+1) in cell units: overlap with positive area
        cx0 = math.floor((x0 - ox) / resolution + _EDGE_TOLERANCE)
        cy0 = math.floor((y0 - oy) / resolution + _EDGE_TOLERANCE)
        cx1 = math.ceil((x1 - ox) / resolution - _EDGE_TOLERANCE)
        cy1 = math.ceil((y1 - oy) / resolution - _EDGE_TOLERANCE)
        cx0, cy0 = max(cx0, 0), max(cy0, 0)
        cx1, cy1 = min(cx1, width), min(cy1, height)
        if cx0 >= cx1 or cy0 >= cy1:
            raise _CellError(k, f"obstacle {k}: [{x0}, {y0}, {x1}, {y1}] lies wholly outside "
                                f"the map ({size_m[0]} x {size_m[1]} m from ({ox}, {oy}))")
        blocked[cy0:cy1, cx0:cx1] = True
    cells = blocked.astype(np.uint8) * OCCUPIED
    return GridMap(cells, resolution=resolution, origin=origin, name=name,
                   unknown_is_obstacle=unknown_is_obstacle)
