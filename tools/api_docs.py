"""Build the API reference from the docstrings with pdoc: the public modules only
(the package root, `judges`, `learning`, `planning`, `tools`, `bench`, `cli`), as HTML.

    python tools/api_docs.py             # writes docs/api/ (not kept in the repository)
    python tools/api_docs.py -o FOLDER
    python tools/api_docs.py --serve     # browse it at http://localhost:8080

pdoc is in the `test` extra.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
PUBLIC = (
    "dlgjk_jax",
    "dlgjk_jax.judges",
    "dlgjk_jax.learning",
    "dlgjk_jax.planning",
    "dlgjk_jax.tools",
    "dlgjk_jax.bench",
    "dlgjk_jax.cli",
)
"""The modules whose names are public; `dlgjk_jax._src` is the implementation."""
PRIVATE = r"!dlgjk_jax\.(?!judges$|learning$|planning$|tools$|bench$|cli$).*"
"""pdoc's pattern that leaves out every other submodule."""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=ROOT / "docs" / "api")
    parser.add_argument("--serve", action="store_true", help="serve it instead of writing it")
    args = parser.parse_args(argv)
    import pdoc
    import pdoc.web

    pdoc.render.configure(docformat="google", search=True, show_source=False)
    if args.serve:
        all_modules = pdoc.extract.walk_specs([*PUBLIC, PRIVATE])
        httpd = pdoc.web.DocServer(("localhost", 8080), all_modules)
        print(f"API reference at http://localhost:{httpd.server_port}", flush=True)
        httpd.serve_forever()
        return 0
    pdoc.pdoc(*PUBLIC, PRIVATE, output_directory=args.output)
    print(f"API reference written to {args.output}/index.html")
    return 0


if __name__ == "__main__":
    sys.exit(main())
