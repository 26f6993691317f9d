#!/usr/bin/env bash
# The Python package's CI: a fresh virtualenv in .ci/venv-python (ignored by git), the documented
# install command (`pip install ./python`: maturin from PyPI builds the extension in release,
# in the workspace's target/), the test tools and oracles, then pytest.
#
# Tests that need ../shared, the sherd CLI (target/{release,debug}/sherd, or SHERD_BIN) or an
# oracle skip with a reason without them; SHERD_REQUIRE_DATA=1 makes them fail instead.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.ci/venv-python
python=${PYTHON:-python3}

rm -rf "$venv"
"$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip

start=$(date +%s)
"$venv/bin/python" -m pip install --quiet ./python
echo "python: wheel built and installed in $(( $(date +%s) - start )) s"
"$venv/bin/python" -c "import sherd; print('sherd', sherd.__version__)"

"$venv/bin/python" -m pip install --quiet pytest hdbscan==0.8.44 spectral==0.25 numpy scikit-learn
# Run from the repository root with the venv's pytest, so that `import sherd` finds the installed
# package, never the source folder python/sherd (which has no compiled module).
"$venv/bin/pytest" -q -ra python/tests "$@"
