#!/usr/bin/env bash
# The docs site's checks, as CI (.ci/run) runs them: the generated reference pages
# (docs/cli.md from every command's --help, docs/protocol-schema.md from `evo0-eval schema`)
# are current, and `mkdocs build --strict` passes, offline (no CDN, no web fonts) into site/.
# A stale page fails: regenerate it with `.venv/bin/python scripts/gen_cli_docs.py`.
set -euo pipefail
cd "$(dirname "$0")/.."
export NO_MKDOCS_2_WARNING=1
.venv/bin/python scripts/gen_cli_docs.py --check
.venv/bin/mkdocs build --strict --quiet
echo "docs: site/ built (mkdocs --strict), generated pages current"
