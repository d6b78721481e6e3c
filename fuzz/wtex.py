"""Reading and writing the `.wtex` container's sections (docs/FORMAT.md, container), CRCs
recomputed: shared by the fuzzing scripts."""
import struct, zlib


def read_sections(b):
    """The `[tag, payload]` pairs of a container, in table order."""
    n = struct.unpack_from("<I", b, 8)[0]
    secs = []
    for k in range(n):
        tag, off, ln, _ = struct.unpack_from("<4sQQI", b, 12 + 24 * k)
        secs.append([tag, b[off:off + ln]])
    return secs


def write_container(secs):
    """The container bytes of `[tag, payload]` pairs, table and payload CRCs recomputed."""
    n = len(secs)
    head = bytearray(b"WTEX" + struct.pack("<HHI", 1, 0, n))
    off = 12 + 24 * n + 4
    for tag, data in secs:
        head += tag + struct.pack("<QQI", off, len(data), zlib.crc32(data))
        off += len(data)
    head += struct.pack("<I", zlib.crc32(bytes(head)))
    return bytes(head) + b"".join(s[1] for s in secs)
