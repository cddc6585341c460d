#!/usr/bin/env bash
# The README's test command (and CI's): set up .venv/ and run the test suite.
#   bash scripts/test.sh          default suite (aimed at about 6 min on 2 cores)
#   bash scripts/test.sh --slow   only the slow-marked checks
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
# nodes in tests talk only on localhost, on a domain of their own
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# shared-memory files that dead Fast DDS participants left (killed runs pile up thousands a day, and
# new participants then start slowly or fail to lock a port); only files no live process holds
.venv/bin/python scripts/clean_shm.py || true
if [ "${1:-}" = "--slow" ]; then
  shift
  exec .venv/bin/python -m pytest -m slow "$@"
fi
# the numba kernels compiled once, here (a fresh clone has no cache), before two workers (pytest-xdist)
# load them: the graph's and the batched ones (evaluation, training) at once, a core each (about 45 s on
# a cold cache, a few seconds on a warm one); node-graph tests then run one after another on one worker,
# the rest beside them (test/conftest.py: GRAPH_MODULES, BAG_MODULES); one numba and one torch thread
# per worker on the two cores
export NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1
.venv/bin/python -c "from robofish_ros.control.warm import graph_kernels; graph_kernels()" &
graph_warm=$!
# (a background job of a non-interactive shell ignores Ctrl-C: it is ended with the script, whatever ends it)
trap 'kill "$graph_warm" 2>/dev/null || true' EXIT INT TERM
.venv/bin/python -c "from robofish_ros.evaluation.warm import batch_kernels; batch_kernels()"
wait "$graph_warm"
trap - EXIT INT TERM
exec .venv/bin/python -m pytest -n 2 --dist loadgroup --durations=15 "$@"
