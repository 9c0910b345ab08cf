"""Licence report of every installed Python distribution and every pretrained model -> docs/LICENSES.md.

Python packages come from ``importlib.metadata`` of the interpreter that runs this script (run it with the
project's venv: ``.venv/bin/python scripts/licenses.py``); models come from ``campus_shared.assets.MODELS``.
A package's licence is its ``License-Expression`` (PEP 639), else its ``License`` field when that is short,
else its ``License :: ...`` trove classifiers; ``UNKNOWN`` when none is declared (such rows are listed again
at the end, to be checked by hand). Packages whose licence looks copyleft (GPL, LGPL, AGPL, MPL, EPL) are
flagged, because the suite ships as one container image.

Usage::

    .venv/bin/python scripts/licenses.py            # writes docs/LICENSES.md
    .venv/bin/python scripts/licenses.py --check    # exit 1 if docs/LICENSES.md is not up to date
    .venv/bin/python scripts/licenses.py --out -    # print to stdout
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata as md
import importlib.util
import re
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from campus_shared.assets import MODELS, ModelAsset

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "docs" / "LICENSES.md"

#: A ``License`` metadata field longer than this is the full licence text, not a name.
MAX_LICENSE_FIELD_CHARS = 80
UNKNOWN = "UNKNOWN"
_COPYLEFT = re.compile(
    r"\b(A?GPL|LGPL|GNU (Affero |Lesser |Library )?General Public|MPL|Mozilla|EPL|Eclipse)", re.I
)
#: Trove classifier prefix of licences.
_TROVE = "License :: "
#: Distributions of this repository itself (not third-party).
OWN_DISTRIBUTIONS = frozenset({"campustrack"})


class LicenceReportError(Exception):
    """The report could not be written or is out of date."""


@dataclass(frozen=True, slots=True)
class PackageLicence:
    """One installed distribution and the licence it declares."""

    name: str
    version: str
    licence: str
    source: str
    """Where the licence came from: ``expression``, ``field``, ``classifier`` or ``none``."""

    @property
    def copyleft(self) -> bool:
        return bool(_COPYLEFT.search(self.licence))


def _field(meta: md.PackageMetadata, key: str) -> str | None:
    """A metadata field, or None when it is absent (``PackageMetadata`` is typed without ``get``)."""
    value: str | None = meta.get(key)  # type: ignore[attr-defined]
    return value


def licence_of(meta: md.PackageMetadata) -> tuple[str, str]:
    """``(licence, source)`` declared by a distribution's metadata."""
    expression = (_field(meta, "License-Expression") or "").strip()
    if expression:
        return expression, "expression"
    field = (_field(meta, "License") or "").strip()
    if field and field.upper() != UNKNOWN and len(field) <= MAX_LICENSE_FIELD_CHARS and "\n" not in field:
        return field, "field"
    classifiers = [
        c[len(_TROVE) :].split(" :: ")[-1]
        for c in (meta.get_all("Classifier") or [])
        if c.startswith(_TROVE) and c.strip() != "License :: OSI Approved"
    ]
    if classifiers:
        return "; ".join(sorted(set(classifiers))), "classifier"
    if field:  # a long field is a full licence text: name its first line
        return field.splitlines()[0].strip()[:MAX_LICENSE_FIELD_CHARS], "field"
    return UNKNOWN, "none"


def installed_packages(distributions: Iterable[md.Distribution] | None = None) -> list[PackageLicence]:
    """Every installed third-party distribution (one row per name, sorted case-insensitively)."""
    seen: dict[str, PackageLicence] = {}
    for dist in md.distributions() if distributions is None else distributions:
        name = (_field(dist.metadata, "Name") or "").strip()
        if not name or name.lower() in OWN_DISTRIBUTIONS:
            continue
        licence, source = licence_of(dist.metadata)
        seen.setdefault(name.lower(), PackageLicence(name, dist.version, licence, source))
    return sorted(seen.values(), key=lambda p: p.name.lower())


#: JavaScript and CSS served to browsers from a Python package (the config API's /docs and /redoc): file
#: in ``fastapi_offline/static``, the npm package it is a build of, its version and licence.
BUNDLED_WEB_ASSETS: tuple[tuple[str, str, str, str], ...] = (
    ("swagger-ui-bundle.js", "swagger-ui-dist", "5.32.6", "Apache-2.0"),
    ("swagger-ui.css", "swagger-ui-dist", "5.32.6", "Apache-2.0"),
    ("redoc.standalone.js", "redoc", "2.5.3", "MIT"),
    ("favicon.png", "fastapi-offline", "1.7.7", "MIT"),
)


def bundled_web_assets() -> list[tuple[str, str, str, str, str]]:
    """``BUNDLED_WEB_ASSETS`` with each installed file's sha256 (``not installed`` when it is missing)."""
    spec = importlib.util.find_spec("fastapi_offline")
    folder = Path(spec.origin).parent / "static" if spec is not None and spec.origin else None
    out = []
    for file, package, version, licence in BUNDLED_WEB_ASSETS:
        path = folder / file if folder is not None else None
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path and path.is_file() else "not installed"
        out.append((file, package, version, licence, digest))
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(
    packages: Sequence[PackageLicence],
    models: Sequence[ModelAsset],
    web_assets: Sequence[tuple[str, str, str, str, str]] = (),
) -> str:
    """The markdown report (deterministic: no dates, sorted rows, so ``--check`` can compare it)."""
    lines = [
        "# Licences of dependencies and models",
        "",
        "Generated by `.venv/bin/python scripts/licenses.py` from the installed distributions",
        "(`importlib.metadata`) and the models table (`campus_shared.assets.MODELS`). Do not edit by hand;",
        "re-run it after `make lock` / `make install`. CampusTrack itself is Apache-2.0.",
        "",
        "## Models",
        "",
        "Models are data, never committed; `make models` checks each file's sha256.",
        "",
        "| file | role | licence | sha256 |",
        "|---|---|---|---|",
    ]
    lines += [f"| `{m.file}` | {_cell(m.role)} | {_cell(m.licence)} | `{m.sha256[:16]}...` |" for m in models]
    restricted = [m for m in models if "non-commercial" in m.licence.lower()]
    if restricted:
        lines += [
            "",
            "Note: "
            + ", ".join(f"`{m.file}`" for m in restricted)
            + (" carries" if len(restricted) == 1 else " carry")
            + " a non-commercial restriction on its training data; the permissive alternative is"
            " `person-reidentification-retail-0248.onnx` (the camera config's `detector.embedding_model`).",
        ]
    lines += [
        "",
        f"## Python packages ({len(packages)} installed)",
        "",
        "| package | version | licence | declared in |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {_cell(p.name)} | {_cell(p.version)} | {_cell(p.licence)}"
        f"{' **(copyleft)**' if p.copyleft else ''} | {p.source} |"
        for p in packages
    ]
    if web_assets:
        lines += [
            "",
            "## Bundled web assets",
            "",
            "Served by the config API's `/docs` and `/redoc` from the `fastapi-offline` wheel (no CDN);",
            "the files are the npm builds, byte for byte. Check after a `fastapi-offline` upgrade and update",
            "`BUNDLED_WEB_ASSETS` in scripts/licenses.py.",
            "",
            "| file | npm package | version | licence | sha256 |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| `{f}` | {pkg} | {ver} | {lic} | `{digest}` |" for f, pkg, ver, lic, digest in web_assets
        ]
    copyleft = [p for p in packages if p.copyleft]
    unknown = [p for p in packages if p.licence == UNKNOWN]
    lines += ["", "## To review", ""]
    lines.append(
        "Copyleft: " + (", ".join(f"{p.name} ({p.licence})" for p in copyleft) if copyleft else "none") + "."
    )
    lines.append(
        "No licence declared in the metadata: "
        + (", ".join(p.name for p in unknown) if unknown else "none")
        + "."
    )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="output file, or - for stdout")
    parser.add_argument("--check", action="store_true", help="exit 1 if the output file differs")
    args = parser.parse_args(argv)
    text = render(installed_packages(), MODELS, bundled_web_assets())
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    if args.check:
        current = out.read_text() if out.is_file() else ""
        if current != text:
            print(f"{out} is out of date: run scripts/licenses.py", file=sys.stderr)
            return 1
        return 0
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    except OSError as exc:
        raise LicenceReportError(f"cannot write {out}: {exc}") from exc
    print(f"wrote {out} ({text.count(chr(10))} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
