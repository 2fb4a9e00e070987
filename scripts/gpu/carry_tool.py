#!/usr/bin/env python3
"""Helpers of scripts/gpu/prepare_carry.sh (Debian 12, run here, never on the GPU machine).

  carry_tool.py missing ROOT STUBS...    sonames NEEDED by ROOT's ELF files that neither ROOT,
                                         the base system (glibc, libstdc++, libgcc_s) nor the
                                         stub list provides; one per line
  carry_tool.py stubs ROOT LIBDIR STUBS... writes LIBDIR/<soname> for each stub: a shared
                                         object defining every symbol that ROOT's ELF files
                                         take from that library (functions abort with a
                                         message, data are zero bytes)
  carry_tool.py check ROOT STUBS...     exits 1 naming every unresolved soname or symbol

A stub stands in for a library that OpenCV's imgcodecs/core link but this project never
reaches (GDAL, GDCM, OpenEXR, GLX): cv::imread/imwrite of JPEG/PNG never call them, and
they would bring hundreds of megabytes of further dependencies.
"""
import os
import re
import subprocess
import sys
import tempfile

BASE = {
    "libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "librt.so.1",
    "ld-linux-x86-64.so.2", "libstdc++.so.6", "libgcc_s.so.1", "libutil.so.1",
    "libresolv.so.2",
}
# Called when imgcodecs builds its codec list (first imread/imencode): harmless as no-ops.
NOOP = {"GDALAllRegister"}
SYSTEM_DIRS = ["/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu"]


def is_elf(path):
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"\x7fELF"
    except OSError:
        return False


def elf_files(root):
    for d, _, files in os.walk(root):
        for name in files:
            p = os.path.join(d, name)
            if not os.path.islink(p) and is_elf(p) and ".so" in name:
                yield p


def needed(path):
    out = subprocess.run(["readelf", "-d", path], capture_output=True, text=True).stdout
    return re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out)


def provided(root):
    names = set()
    for d, _, files in os.walk(root):
        for name in files:
            if ".so" in name:
                names.add(name)
    return names


def cmd_missing(root, stubs):
    have = provided(root) | BASE | set(stubs)
    miss = set()
    for f in elf_files(root):
        for n in needed(f):
            if n not in have:
                miss.add(n)
    for n in sorted(miss):
        print(n)


def dyn_symbols(path, defined, with_bind=False):
    """{name: (type, size, version_or_None)} of the dynamic symbol table."""
    out = subprocess.run(["readelf", "--dyn-syms", "-W", path], capture_output=True,
                         text=True).stdout
    syms = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) < 8 or not parts[0].rstrip(":").isdigit():
            continue
        size, typ, bind, ndx, name = parts[2], parts[3], parts[4], parts[6], parts[7]
        if (ndx != "UND") != defined:
            continue
        version = None
        if "@" in name:
            name, _, version = name.partition("@")
            version = version.lstrip("@").split(" ")[0]
        size = int(size, 16) if size.startswith("0x") else int(size)
        syms[name] = (typ, size, version) if not with_bind else (typ, size, version, bind)
    return syms


def system_lib(soname):
    for d in SYSTEM_DIRS:
        p = os.path.join(d, soname)
        if os.path.exists(p):
            return os.path.realpath(p)
    sys.exit(f"carry_tool: {soname}: not installed here, cannot read its symbols for the stub")


def cmd_stubs(root, libdir, stubs):
    users = [f for f in elf_files(root)]
    for soname in stubs:
        clients = [f for f in users if soname in needed(f)]
        if not clients:
            continue
        real = dyn_symbols(system_lib(soname), defined=True)
        want = {}
        for c in clients:
            for name, (typ, size, ver) in dyn_symbols(c, defined=False).items():
                if name in real:
                    if ver and ver not in ("", "Base"):
                        sys.exit(f"carry_tool: {c} takes {name}@{ver} from {soname}: versioned "
                                 "stubs are not supported; carry the real library instead")
                    want[name] = real[name]
        lines = ["#include <stdio.h>", "#include <stdlib.h>",
                 f'static void die(const char* s) {{ fprintf(stderr, "mshape GPU carry: '
                 f'{soname} is a stub (scripts/gpu/prepare_carry.sh); %s was called\\n", s); '
                 'abort(); }']
        for name, (typ, size, _) in sorted(want.items()):
            if typ in ("FUNC", "IFUNC") and (name in NOOP or re.search(r"(C[123]|D[012])E", name)):
                # C++ constructors/destructors: static objects of the client
                # (e.g. imgcodecs' default Imf::Chromaticities) run them at
                # load and exit; they stay zero bytes.
                lines.append(f"void {name}(void) {{}}")
            elif typ in ("FUNC", "IFUNC"):
                lines.append(f'void {name}(void) {{ die("{name}"); }}')
            else:
                lines.append(f"char {name}[{max(size, 8)}] __attribute__((aligned(16)));")
        with tempfile.NamedTemporaryFile("w", suffix=".c", delete=False) as src:
            src.write("\n".join(lines) + "\n")
        out = os.path.join(libdir, soname)
        subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-w", f"-Wl,-soname,{soname}", "-o",
                        out, src.name], check=True)
        os.unlink(src.name)
        print(f"stub {soname}: {len(want)} symbols for {len(clients)} client(s)")


def cmd_check(root, stubs):
    have = provided(root) | BASE
    libdirs = {}
    for d, _, files in os.walk(root):
        for name in files:
            if ".so" in name:
                libdirs.setdefault(name, os.path.join(d, name))
    bad = []
    for f in elf_files(root):
        for n in needed(f):
            if n not in have:
                bad.append(f"{os.path.relpath(f, root)}: NEEDED {n} not carried")
    # Every undefined, non-weak symbol of a carried library must be defined by
    # one of its carried NEEDED libraries or by the base system (BIND_NOW).
    for f in elf_files(root):
        und = dyn_symbols(f, defined=False, with_bind=True)
        src = [n for n in needed(f) if n in libdirs]
        if not src:
            continue
        defs = set()
        for n in src:
            defs |= set(dyn_symbols(os.path.realpath(libdirs[n]), defined=True))
        for name, (typ, _, ver, bind) in und.items():
            # Weak symbols and the base system's (versioned glibc/libstdc++) are not checked.
            if name in defs or bind == "WEAK":
                continue
            if ver and re.match(r"(GLIBC|GLIBCXX|CXXABI|GCC)_", ver):
                continue
            bad.append(f"{os.path.relpath(f, root)}: {name} not defined by carried "
                       f"{', '.join(src)}")
    if bad:
        print("\n".join(sorted(set(bad))[:40]))
        sys.exit(1)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    cmd, root = sys.argv[1], sys.argv[2]
    if cmd == "missing":
        cmd_missing(root, sys.argv[3:])
    elif cmd == "stubs":
        cmd_stubs(root, sys.argv[3], sys.argv[4:])
    elif cmd == "check":
        cmd_check(root, sys.argv[3:])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
