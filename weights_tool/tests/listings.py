"""The official state-dict listings, shared by the weights_tool tests.

The official state-dict listings (every key, shape and dtype of the two official
configurations, as printed from the official model) are committed under the repository's
``tests/data/``. A missing listing is a test failure, never a skip or a fallback to the schema
(the schema is what the listings check).
"""
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "tests" / "data"


def read_listing(backbone):
    """([(key, shape tuple, dtype str)], {"entries": n, "parameters": n}) of a listing."""
    path = DATA / f"official-state-dict-{backbone}.txt"
    assert path.is_file(), f"missing test data {path}"
    entries, header = [], {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        if line.startswith("#"):
            for tok in line[1:].split():
                if tok.startswith("entries="):
                    header["entries"] = int(tok.split("=")[1])
                elif tok.startswith("parameters="):
                    header["parameters"] = int(tok.split("=")[1])
            continue
        name, shape, dtype = line.split()
        dims = () if shape == "scalar" else tuple(int(d) for d in shape.split("x"))
        entries.append((name, dims, dtype))
    return entries, header
