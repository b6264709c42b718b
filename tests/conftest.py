from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"real data not present at {SHARED}")
    return SHARED


#: the real YCB-Video meshes of all 21 classes (YCB-Video model frame, with points.xyz)
YCBV_MODELS = SHARED / "ycbv_real" / "models"


@pytest.fixture(scope="session")
def ycbv_models() -> Path:
    """The real YCB-Video models folder (the scanned meshes: inner walls, handles; not the
    coarse surfaces rebuilt from points in ../shared/data/ycbv_models)."""
    if not (YCBV_MODELS / "025_mug" / "textured_simple.obj").is_file():
        pytest.skip(f"the real YCB-Video models are not present at {YCBV_MODELS}")
    return YCBV_MODELS


@pytest.fixture(autouse=True, scope="session")
def _cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    import os

    os.environ.setdefault("DATAGEN_CACHE", str(tmp_path_factory.mktemp("cache")))
