# Sourced by the bisect scripts: `worktrees PREFIX COMMIT...` checks each commit out (by its short hash, so
# HEAD moving during a run changes nothing) in a worktree of its own under a new $work folder, removed
# with it when the script exits; sets $work, the array $commits, $rows (the figures' file in $work) and
# $py (this checkout's venv python, which runs every commit's probe).
worktrees() {
  local prefix=$1 c
  shift
  work=$(mktemp -d "/tmp/$prefix-XXXXXX")
  rows=$work/rows.txt
  py=$PWD/.venv/bin/python
  commits=()
  for c in "$@"; do commits+=("$(git rev-parse --short "$c")"); done
  trap 'for c in "${commits[@]}"; do git worktree remove --force "$work/$c" 2>/dev/null || true; done; rm -rf "$work"' EXIT
  for c in "${commits[@]}"; do git worktree add -q --detach "$work/$c" "$c"; done
}
