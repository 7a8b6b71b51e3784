"""MkDocs hooks for the docs site: the home page is the README (its ``docs/`` links made relative), and the figures
the pages show from ``results/`` are published beside them."""

from __future__ import annotations

import pathlib
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parents[1]


def on_files(files: Any, config: Any) -> Any:
    """Publish every PNG under ``results/`` (the pages link them as ``../results/...``) at ``results/...``."""
    from mkdocs.structure.files import File

    for png in sorted((ROOT / "results").rglob("*.png")):
        files.append(File(str(png.relative_to(ROOT)), str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """The README as the home page; links into ``results/`` as the site lays them out."""
    if page.file.src_uri == "index.md":
        markdown = (ROOT / "README.md").read_text().replace("](docs/", "](")
    return markdown.replace("](../results/", "](results/")
