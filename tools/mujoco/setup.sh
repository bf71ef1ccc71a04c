# Sourced by tools/mujoco-demo and tools/mujoco-record, from the
# repository's root: MuJoCo's Python dependencies (mujoco, numpy, lcm from
# PyPI) in a virtual environment under target/, truetrack built, and the
# Python message types generated. Sets `venv`.
venv=target/mujoco-venv
if ! "$venv/bin/python" -c 'import mujoco, numpy, lcm' 2>/dev/null; then
  echo "$(basename "$0"): installing mujoco, numpy and lcm into $venv" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q mujoco numpy lcm
fi
cargo build -q --release -p truetrack
[ -d target/lcmtypes/python/truetrack ] || tools/build-lcmtypes target/lcmtypes >/dev/null

# Wait until the daemon whose stderr goes to $1 has subscribed (its
# start-up line), or 20 s.
wait_for_daemon() {
  local w
  for ((w = 0; w < 200; w++)); do
    grep -q "^truetrack: running" "$1" 2>/dev/null && return 0
    sleep 0.1
  done
}
