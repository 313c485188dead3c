#!/usr/bin/env python3
"""Flash and RAM use of the firmware image, from its ELF section headers and symbol table (no
binutils for ARM needed): flash holds every allocated section below 0x20000000 plus the initial
values of .data; RAM holds .data, .bss and .uninit, and memory.x gives the stack its own 16 KiB at
the bottom of SRAM. The largest symbols (the blob, the frames, the arena) are listed apart.

    python3 firmware/size.py ELF
"""
import struct
import sys

RAM_BASE = 0x2000_0000
FLASH_BUDGET, RAM_BUDGET, STACK = 1024 * 1024, 384 * 1024, 16 * 1024


def sections(elf: bytes):
    assert elf[:4] == b"\x7fELF" and elf[4] == 1 and elf[5] == 1, "a 32-bit little-endian ELF"
    shoff, = struct.unpack_from("<I", elf, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", elf, 0x2E)
    raw = [struct.unpack_from("<IIIIIIIIII", elf, shoff + i * shentsize) for i in range(shnum)]
    strtab = raw[shstrndx]
    name = lambda off: elf[strtab[4] + off:elf.index(b"\0", strtab[4] + off)].decode()
    return [(name(s[0]), s) for s in raw]


def demangle(name: str) -> str:
    """`_ZN12dsn_firmware5ARENA17h...E` -> `dsn_firmware::ARENA` (legacy Rust mangling, hash dropped)."""
    if not name.startswith("_ZN"):
        return name
    parts, i = [], 3
    while i < len(name) and name[i].isdigit():
        j = i
        while name[j].isdigit():
            j += 1
        n = int(name[i:j])
        parts.append(name[j:j + n])
        i = j + n
    if parts and parts[-1].startswith("h") and len(parts[-1]) == 17:
        parts.pop()
    return "::".join(p.replace("$u7b$", "{").replace("$u7d$", "}") for p in parts)


def main() -> None:
    elf = open(sys.argv[1], "rb").read()
    secs = sections(elf)
    flash = ram = 0
    rows = []
    for name, (_, typ, flags, addr, off, size, link, *_rest) in secs:
        if not flags & 2 or size == 0:  # SHF_ALLOC
            continue
        in_ram = addr >= RAM_BASE
        if in_ram:
            ram += size
            if typ != 8:  # not NOBITS: the initial values are copied from flash
                flash += size
        else:
            flash += size
        rows.append((name, addr, size, "RAM" if in_ram else "flash"))
    for name, addr, size, where in rows:
        print(f"  {name:<16} 0x{addr:08x} {size:>9} bytes  {where}")
    # The largest symbols.
    symtab = next(s for n, s in secs if s[1] == 2)  # SHT_SYMTAB
    strtab = secs[symtab[6]][1]
    syms = []
    for i in range(symtab[5] // 16):
        st_name, value, size, info, _, _ = struct.unpack_from("<IIIBBH", elf, symtab[4] + i * 16)
        if size >= 16 * 1024:
            n = elf[strtab[4] + st_name:elf.index(b"\0", strtab[4] + st_name)].decode()
            syms.append((size, n, value))
    for size, n, value in sorted(syms, reverse=True):
        print(f"  symbol {demangle(n):<40} 0x{value:08x} {size:>9} bytes")
    print(f"flash: {flash} bytes ({flash / 1024:.1f} KiB of a {FLASH_BUDGET // 1024} KiB budget)")
    print(f"RAM: {ram} bytes of .data/.bss + {STACK} bytes of stack = {(ram + STACK) / 1024:.1f} KiB "
          f"of a {RAM_BUDGET // 1024} KiB budget")
    if flash > FLASH_BUDGET or ram + STACK > RAM_BUDGET:
        sys.exit("over budget")


if __name__ == "__main__":
    main()
