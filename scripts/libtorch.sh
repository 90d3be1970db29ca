#!/usr/bin/env bash
# CPU libtorch 2.13.0 (the version tch 0.26 expects) for the `train` feature, from PyPI wheels,
# into the ignored folder .libtorch/ at the repository root. Nothing else on the machine is needed
# but python3 with pip and a C compiler (which torch-sys needs anyway).
#
#   source scripts/libtorch.sh        # fetches once, then exports LIBTORCH and LD_LIBRARY_PATH
#   eval "$(scripts/libtorch.sh)"      # the same from a shell that runs it
#
# What it assembles, and why:
# - torch 2.13.0 (cp311, manylinux_2_28 x86_64) carries torch/include and torch/lib. Only
#   libtorch_cpu.so, libc10.so and libgomp.so.1 are taken from torch/lib: the CUDA libraries
#   (libtorch_cuda.so...) stay out, so torch-sys links the CPU build only (it adds -ltorch_cuda
#   only when libtorch_cuda.so is in the lib folder).
# - libtorch_cpu.so still lists libcudart.so.13 and libcupti.so.13 as needed: they come from the
#   nvidia-cuda-runtime and nvidia-cuda-cupti wheels (the versions torch 2.13.0's cuda-toolkit
#   13.0.3 pins) and sit beside it (its RPATH holds $ORIGIN). No GPU is used or needed.
# - torch-sys links -ltorch; the wheel's libtorch.so needs libtorch_cuda.so, so an empty
#   libtorch.so is compiled in its place (rustc links with --as-needed: binaries end up needing
#   libtorch_cpu.so and libc10.so only).
# - build-version holds "2.13.0", which torch-sys checks against the version it was written for.
#
# Every wheel is checked against the SHA-256 pinned below before anything is extracted; the
# assembled folder is checked (every library present, every needed library resolvable) before it
# is marked complete. A second run with a complete folder does nothing but print the variables.

if [[ "${BASH_SOURCE[0]}" != "${0}" ]]; then
  # Sourced: fetch in a child shell, so that its strict mode stays out of the caller's shell.
  bash "${BASH_SOURCE[0]}" >/dev/null || return 1
  export LIBTORCH
  LIBTORCH="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/.libtorch/libtorch-2.13.0"
  export LD_LIBRARY_PATH="${LIBTORCH}/lib${LD_LIBRARY_PATH:+:${LD_LIBRARY_PATH}}"
  return 0
fi

set -euo pipefail

libtorch_version="2.13.0"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
base="${root}/.libtorch"
dest="${base}/libtorch-${libtorch_version}"

# name==version, wheel file, sha256 (from PyPI's JSON API, checked on the wheels downloaded here).
wheels=(
  "torch==2.13.0 torch-2.13.0-cp311-cp311-manylinux_2_28_x86_64.whl 60fcdcb2f3876e21146cb4524ef06397d727ca9ad5f020818547e25075fe3cb7"
  "nvidia-cuda-runtime==13.0.96 nvidia_cuda_runtime-13.0.96-py3-none-manylinux2014_x86_64.manylinux_2_17_x86_64.whl 7f82250d7782aa23b6cfe765ecc7db554bd3c2870c43f3d1821f1d18aebf0548"
  "nvidia-cuda-cupti==13.0.85 nvidia_cuda_cupti-13.0.85-py3-none-manylinux_2_25_x86_64.whl 4eb01c08e859bf924d222250d2e8f8b8ff6d3db4721288cf35d14252a4d933c8"
)
libs=(libtorch_cpu.so libc10.so libgomp.so.1 libcudart.so.13 libcupti.so.13 libtorch.so)

# The downloaded file of the i-th wheel above.
libtorch_wheel() { echo "${base}/wheels/$(echo "${wheels[$1]}" | cut -d' ' -f2)"; }

libtorch_log() { echo "libtorch.sh: $*" >&2; }

libtorch_fetch_wheel() {
  local spec="$1" file="$2" sha="$3"
  local path="${base}/wheels/${file}"
  if [[ -f "${path}" ]] && echo "${sha}  ${path}" | sha256sum --check --status; then
    return 0
  fi
  rm -f "${path}"
  libtorch_log "downloading ${spec} from PyPI"
  python3 -m pip download --quiet --no-cache-dir --no-deps --only-binary :all: \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    --python-version 3.11 --implementation cp --abi cp311 --abi abi3 --abi none \
    --dest "${base}/wheels" "${spec}" >&2
  if ! echo "${sha}  ${path}" | sha256sum --check --status; then
    libtorch_log "${file}: SHA-256 does not match the pinned ${sha}"
    return 1
  fi
}

# Extracts the members ending in one of the given suffixes from a wheel: the part of each
# member's path after `strip` becomes its path under the destination.
libtorch_extract() {
  python3 - "$@" <<'EOF'
import os, shutil, sys, zipfile
wheel, strip, out, *wanted = sys.argv[1:]
with zipfile.ZipFile(wheel) as z:
    for info in z.infolist():
        name = info.filename
        if info.is_dir() or not name.startswith(strip):
            continue
        rel = name[len(strip):]
        if not any(rel == w or (w.endswith("/") and rel.startswith(w)) for w in wanted):
            continue
        target = os.path.join(out, rel)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with z.open(info) as src, open(target, "wb") as dst:
            shutil.copyfileobj(src, dst)
EOF
}

libtorch_assemble() {
  mkdir -p "${base}/wheels"
  local entry spec file sha
  for entry in "${wheels[@]}"; do
    read -r spec file sha <<<"${entry}"
    libtorch_fetch_wheel "${spec}" "${file}" "${sha}"
  done
  local tmp="${dest}.partial"
  rm -rf "${tmp}" && mkdir -p "${tmp}/lib"
  libtorch_log "extracting headers and CPU libraries"
  libtorch_extract "$(libtorch_wheel 0)" "torch/" "${tmp}" \
    include/ lib/libtorch_cpu.so lib/libc10.so lib/libgomp.so.1
  libtorch_extract "$(libtorch_wheel 1)" "nvidia/cu13/" "${tmp}" \
    lib/libcudart.so.13
  libtorch_extract "$(libtorch_wheel 2)" "nvidia/cu13/" "${tmp}" \
    lib/libcupti.so.13
  # The linker wants an unversioned libgomp.so (torch-sys passes -lgomp).
  ln -sf libgomp.so.1 "${tmp}/lib/libgomp.so"
  # The empty libtorch.so that satisfies -ltorch.
  "${CC:-cc}" -shared -o "${tmp}/lib/libtorch.so" -x c /dev/null
  echo "${libtorch_version}" >"${tmp}/build-version"
  libtorch_verify "${tmp}"
  rm -rf "${dest}" && mv "${tmp}" "${dest}"
  touch "${dest}/.complete"
  # The wheels (about 540 MB) are not needed once the folder is complete.
  rm -rf "${base}/wheels"
}

libtorch_verify() {
  local dir="$1" lib
  for lib in "${libs[@]}"; do
    [[ -s "${dir}/lib/${lib}" ]] || { libtorch_log "missing ${dir}/lib/${lib}"; return 1; }
  done
  [[ -f "${dir}/include/torch/csrc/api/include/torch/torch.h" ]] ||
    { libtorch_log "missing the C++ API headers in ${dir}/include"; return 1; }
  [[ "$(cat "${dir}/build-version")" == "${libtorch_version}" ]] ||
    { libtorch_log "${dir}/build-version is not ${libtorch_version}"; return 1; }
  if LD_LIBRARY_PATH="${dir}/lib" ldd "${dir}/lib/libtorch_cpu.so" | grep -q "not found"; then
    libtorch_log "libtorch_cpu.so has unresolved libraries:"
    LD_LIBRARY_PATH="${dir}/lib" ldd "${dir}/lib/libtorch_cpu.so" | grep "not found" >&2
    return 1
  fi
}

if [[ ! -f "${dest}/.complete" ]] || ! libtorch_verify "${dest}"; then
  libtorch_assemble
fi

echo "export LIBTORCH=\"${dest}\""
echo "export LD_LIBRARY_PATH=\"${dest}/lib\${LD_LIBRARY_PATH:+:\${LD_LIBRARY_PATH}}\""
