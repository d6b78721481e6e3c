//! The process's allocator ([`SpillAlloc`]): the system allocator, except that a large block
//! asked for while the large blocks already on the heap pass a limit is placed in a scratch
//! file mapped into memory instead, once [`enable`] has named a folder for them.
//!
//! Why an allocator rather than a store type: the arrays of one value per texel and view that
//! a build holds at its peak (the texel-view store, the residual, its transform's coefficients,
//! the weights, about 80 bytes per texel-view together; `wavetex_capture::unwrap::
//! TEXEL_VIEW_PEAK_BYTES`) are `Vec`s in five crates; placing every block of at least
//! [`LARGE_BYTES`] wherever the budget says keeps them all bounded without a second code path,
//! and the values, so the model's bytes, do not depend on where they are. A file-backed shared
//! mapping is memory the kernel may write back and drop under pressure (a cgroup's limit, or
//! the machine's), where an anonymous one would have to stay: without swap, the difference
//! between a build that finishes and one that is killed.
//!
//! Each spilled block is its own unnamed file (`O_TMPFILE`) in the folder, its disk space
//! reserved at once (`fallocate`: a full disk is refused there, never a `SIGBUS` later), and
//! unlinked from the start, so nothing is left behind however the process ends. Linux only;
//! elsewhere [`enable`] says so and nothing spills. A block whose file cannot be made goes to the
//! heap (counted in [`Stats::refused`]).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI32, AtomicU64, AtomicUsize, Ordering};

/// Smallest block that may spill: 1 MiB (smaller ones always come from the heap). The
/// environment variable `WAVETEX_SPILL_MIN_BYTES`, read once at the first allocation, lowers it
/// (the tests use it to spill a small build's arrays).
pub const LARGE_BYTES: usize = 1 << 20;

/// Bytes before every large block: its record ([`Header`]), a page so that the block keeps any
/// alignment up to a page.
const HEADER: usize = 4096;
const MAGIC_HEAP: u64 = 0x7761_7665_7465_7831; // "wavetex1"
const MAGIC_FILE: u64 = 0x7761_7665_7465_7832;

/// What sits in the page before a large block.
#[repr(C)]
struct Header {
    magic: u64,
    /// Bytes of the whole allocation (header included).
    total: usize,
}

static MIN_LARGE: AtomicUsize = AtomicUsize::new(0);
/// Folder descriptor for the scratch files; -1 while spilling is off.
static DIR_FD: AtomicI32 = AtomicI32::new(-1);
/// Most bytes of large blocks on the heap before the next large block spills.
static HEAP_LIMIT: AtomicU64 = AtomicU64::new(u64::MAX);
static HEAP_LARGE: AtomicU64 = AtomicU64::new(0);
static SPILLED: AtomicU64 = AtomicU64::new(0);
static SPILLED_PEAK: AtomicU64 = AtomicU64::new(0);
static SPILLED_BLOCKS: AtomicU64 = AtomicU64::new(0);
static REFUSED: AtomicU64 = AtomicU64::new(0);

/// The allocator of the `wavetex` binary (see the module doc).
pub struct SpillAlloc;

/// What has spilled so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stats {
    /// Bytes of large blocks in scratch files now.
    pub spilled: u64,
    /// The most bytes in scratch files at one time.
    pub spilled_peak: u64,
    /// Blocks placed in scratch files.
    pub blocks: u64,
    /// Blocks that should have spilled but went to the heap (no file could be made).
    pub refused: u64,
}

/// Spilling from now on: large blocks asked for while the large blocks on the heap take more
/// than `heap_limit` bytes go to unnamed files in `dir`. Fails where the folder cannot be
/// opened or holds no unnamed files (its file system, or not Linux).
pub fn enable(dir: &std::path::Path, heap_limit: u64) -> std::io::Result<()> {
    imp::open_dir(dir)?;
    HEAP_LIMIT.store(heap_limit, Ordering::SeqCst);
    Ok(())
}

/// Bytes free for an unprivileged user in the file system of `dir` (`statvfs`), where it
/// can be read.
pub fn free_bytes(dir: &std::path::Path) -> Option<u64> {
    imp::free_bytes(dir)
}

/// What has spilled so far.
pub fn stats() -> Stats {
    Stats {
        spilled: SPILLED.load(Ordering::Relaxed),
        spilled_peak: SPILLED_PEAK.load(Ordering::Relaxed),
        blocks: SPILLED_BLOCKS.load(Ordering::Relaxed),
        refused: REFUSED.load(Ordering::Relaxed),
    }
}

fn min_large() -> usize {
    let v = MIN_LARGE.load(Ordering::Relaxed);
    if v != 0 {
        return v;
    }
    let v = imp::env_min_large().unwrap_or(LARGE_BYTES).max(HEADER);
    MIN_LARGE.store(v, Ordering::Relaxed);
    v
}

/// Whether `layout` is a large block (one with a header). Depends on the layout alone, so an
/// allocation and its release always agree.
fn is_large(layout: &Layout) -> bool {
    layout.size() >= min_large() && layout.align() <= HEADER
}

impl SpillAlloc {
    unsafe fn alloc_large(&self, layout: Layout, zeroed: bool) -> *mut u8 {
        let Some(total) = layout.size().checked_add(HEADER) else {
            return std::ptr::null_mut();
        };
        let want_file = DIR_FD.load(Ordering::Relaxed) >= 0
            && HEAP_LARGE
                .load(Ordering::Relaxed)
                .saturating_add(total as u64)
                > HEAP_LIMIT.load(Ordering::Relaxed);
        if want_file {
            let base = imp::map_file(total);
            if !base.is_null() {
                let now = SPILLED.fetch_add(total as u64, Ordering::Relaxed) + total as u64;
                SPILLED_PEAK.fetch_max(now, Ordering::Relaxed);
                SPILLED_BLOCKS.fetch_add(1, Ordering::Relaxed);
                // SAFETY: `base` maps `total` >= HEADER writable bytes, page-aligned.
                unsafe {
                    (base as *mut Header).write(Header {
                        magic: MAGIC_FILE,
                        total,
                    });
                    return base.add(HEADER);
                }
            }
            REFUSED.fetch_add(1, Ordering::Relaxed);
        }
        let Ok(outer) = Layout::from_size_align(total, layout.align().max(16)) else {
            return std::ptr::null_mut();
        };
        // SAFETY: `outer` has a non-zero size.
        let base = unsafe {
            if zeroed {
                System.alloc_zeroed(outer)
            } else {
                System.alloc(outer)
            }
        };
        if base.is_null() {
            return base;
        }
        HEAP_LARGE.fetch_add(total as u64, Ordering::Relaxed);
        // SAFETY: `base` holds `total` >= HEADER bytes aligned to at least 16.
        unsafe {
            (base as *mut Header).write(Header {
                magic: MAGIC_HEAP,
                total,
            });
            base.add(HEADER)
        }
    }

    unsafe fn dealloc_large(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc_large`, which wrote the header HEADER bytes before it.
        let (base, header) = unsafe {
            let base = ptr.sub(HEADER);
            (base, (base as *const Header).read())
        };
        match header.magic {
            MAGIC_FILE => {
                SPILLED.fetch_sub(header.total as u64, Ordering::Relaxed);
                imp::unmap(base, header.total);
            }
            _ => {
                debug_assert_eq!(header.magic, MAGIC_HEAP);
                HEAP_LARGE.fetch_sub(header.total as u64, Ordering::Relaxed);
                let outer = Layout::from_size_align(header.total, layout.align().max(16))
                    .expect("the layout it was allocated with");
                // SAFETY: allocated by `System` with `outer`.
                unsafe { System.dealloc(base, outer) }
            }
        }
    }
}

// SAFETY: every block is either the system allocator's (small blocks, as they are) or a large
// block with its header, allocated and released by the same path as `is_large` of its layout
// says; large blocks are aligned to their layout (HEADER keeps page alignment).
unsafe impl GlobalAlloc for SpillAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if is_large(&layout) {
            unsafe { self.alloc_large(layout, false) }
        } else {
            unsafe { System.alloc(layout) }
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if is_large(&layout) {
            unsafe { self.alloc_large(layout, true) }
        } else {
            unsafe { System.alloc_zeroed(layout) }
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if is_large(&layout) {
            unsafe { self.dealloc_large(ptr, layout) }
        } else {
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let Ok(new_layout) = Layout::from_size_align(new_size, layout.align()) else {
            return std::ptr::null_mut();
        };
        if !is_large(&layout) && !is_large(&new_layout) {
            return unsafe { System.realloc(ptr, layout, new_size) };
        }
        // SAFETY: as `GlobalAlloc::realloc`'s default: a new block, the common prefix copied.
        unsafe {
            let new = self.alloc(new_layout);
            if !new.is_null() {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
            new
        }
    }
}

#[cfg(target_os = "linux")]
mod imp {
    use super::{DIR_FD, HEADER};
    use std::sync::atomic::Ordering;

    pub fn open_dir(dir: &std::path::Path) -> std::io::Result<()> {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "NUL in path"))?;
        // SAFETY: a valid C string; the descriptor is kept for the process's life.
        let fd = unsafe {
            libc::open(
                c.as_ptr(),
                libc::O_DIRECTORY | libc::O_RDONLY | libc::O_CLOEXEC,
            )
        };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // One unnamed file now, so that a file system without them is an error here.
        // SAFETY: `fd` is an open folder.
        let probe = unsafe {
            libc::openat(
                fd,
                c".".as_ptr(),
                libc::O_TMPFILE | libc::O_RDWR | libc::O_CLOEXEC,
                0o600,
            )
        };
        if probe < 0 {
            let e = std::io::Error::last_os_error();
            // SAFETY: closing our own descriptor.
            unsafe { libc::close(fd) };
            return Err(e);
        }
        // SAFETY: closing our own descriptors.
        unsafe { libc::close(probe) };
        let old = DIR_FD.swap(fd, Ordering::SeqCst);
        if old >= 0 {
            // SAFETY: the previous folder's descriptor, no longer read.
            unsafe { libc::close(old) };
        }
        Ok(())
    }

    /// `total` bytes of a new unnamed file in the folder, reserved and mapped shared; null
    /// where any step fails (the file is closed and gone then).
    pub fn map_file(total: usize) -> *mut u8 {
        let dir = DIR_FD.load(Ordering::Relaxed);
        // SAFETY: plain system calls on our own descriptors; the mapping outlives the file's
        // descriptor, and the file is unnamed, so it goes when the mapping does.
        unsafe {
            let fd = libc::openat(
                dir,
                c".".as_ptr(),
                libc::O_TMPFILE | libc::O_RDWR | libc::O_CLOEXEC,
                0o600,
            );
            if fd < 0 {
                return std::ptr::null_mut();
            }
            let ok = libc::fallocate(fd, 0, 0, total as libc::off_t) == 0;
            let p = if ok {
                libc::mmap(
                    std::ptr::null_mut(),
                    total,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    fd,
                    0,
                )
            } else {
                libc::MAP_FAILED
            };
            libc::close(fd);
            if p == libc::MAP_FAILED {
                return std::ptr::null_mut();
            }
            debug_assert_eq!(p as usize % HEADER, 0);
            p as *mut u8
        }
    }

    pub fn free_bytes(dir: &std::path::Path) -> Option<u64> {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
        // SAFETY: a valid C string and a zeroed out-parameter of the right type.
        unsafe {
            let mut s: libc::statvfs = std::mem::zeroed();
            if libc::statvfs(c.as_ptr(), &mut s) != 0 {
                return None;
            }
            Some((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
        }
    }

    pub fn unmap(base: *mut u8, total: usize) {
        // SAFETY: `base` is a mapping of `total` bytes made by `map_file`.
        unsafe { libc::munmap(base as *mut libc::c_void, total) };
    }

    /// `WAVETEX_SPILL_MIN_BYTES`, read without allocating (this runs inside the allocator).
    pub fn env_min_large() -> Option<usize> {
        // SAFETY: `getenv` with a valid C string; the value is read before any other call.
        let p = unsafe { libc::getenv(c"WAVETEX_SPILL_MIN_BYTES".as_ptr()) };
        if p.is_null() {
            return None;
        }
        // SAFETY: `getenv` returns a NUL-terminated string.
        let bytes = unsafe { std::ffi::CStr::from_ptr(p) }.to_bytes();
        let mut v: usize = 0;
        for &b in bytes {
            if !b.is_ascii_digit() {
                return None;
            }
            v = v.checked_mul(10)?.checked_add(usize::from(b - b'0'))?;
        }
        (v > 0).then_some(v)
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    pub fn open_dir(_: &std::path::Path) -> std::io::Result<()> {
        Err(std::io::Error::new(
            std::io::ErrorKind::Unsupported,
            "spilling to scratch files needs Linux (O_TMPFILE)",
        ))
    }
    pub fn map_file(_: usize) -> *mut u8 {
        std::ptr::null_mut()
    }
    pub fn unmap(_: *mut u8, _: usize) {}
    pub fn free_bytes(_: &std::path::Path) -> Option<u64> {
        None
    }
    pub fn env_min_large() -> Option<usize> {
        None
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// Spilling is process-wide: the tests that turn it on share one folder and one limit
    /// (0: every large block spills), so they agree whichever runs first.
    fn spilling() -> &'static std::path::Path {
        static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
        let dir = DIR.get_or_init(|| tempfile::tempdir().expect("tempdir"));
        enable(dir.path(), 0).expect("spilling in a temporary folder");
        dir.path()
    }

    #[test]
    fn large_blocks_spill_to_unnamed_files_and_keep_their_values() {
        let dir = spilling();
        let before = stats();
        let n = 3 << 20; // 24 MiB of u64
        let mut v: Vec<u64> = (0..n as u64).map(|i| i.wrapping_mul(0x9e37_79b9)).collect();
        let mid = stats();
        assert!(mid.blocks > before.blocks, "{before:?} -> {mid:?}");
        assert!(mid.spilled_peak >= (n * 8) as u64, "{mid:?}");
        // Unnamed: nothing appears in the folder.
        assert_eq!(std::fs::read_dir(dir).expect("read_dir").count(), 0);
        // Growing moves the block to a new file with the values.
        v.reserve_exact(n);
        v.extend((0..n as u64).map(|i| !i));
        for (i, &x) in v.iter().enumerate() {
            let i = i as u64;
            let want = if i < n as u64 {
                i.wrapping_mul(0x9e37_79b9)
            } else {
                !(i - n as u64)
            };
            assert_eq!(x, want, "element {i}");
        }
        // Zeroed blocks read as zeros (the reserved file's pages).
        let z = vec![0u32; 2 << 20];
        assert!(z.iter().all(|&x| x == 0));
        drop((v, z));
        assert_eq!(std::fs::read_dir(dir).expect("read_dir").count(), 0);
    }

    #[test]
    fn spilled_blocks_keep_their_alignment_and_small_ones_stay_on_the_heap() {
        spilling();
        for align in [8, 64, 4096] {
            let layout = Layout::from_size_align(LARGE_BYTES + 12_345, align).expect("layout");
            // SAFETY: a non-zero layout, released below with the same layout.
            unsafe {
                let p = SpillAlloc.alloc(layout);
                assert!(!p.is_null());
                assert_eq!(p as usize % align, 0, "align {align}");
                p.write_bytes(0xab, layout.size());
                assert_eq!(*p.add(layout.size() - 1), 0xab);
                SpillAlloc.dealloc(p, layout);
            }
        }
        assert!(!is_large(
            &Layout::from_size_align(LARGE_BYTES - 1, 8).expect("layout")
        ));
        assert!(!is_large(
            &Layout::from_size_align(LARGE_BYTES, 8192).expect("layout")
        ));
        assert!(is_large(
            &Layout::from_size_align(LARGE_BYTES, 4096).expect("layout")
        ));
    }

    #[test]
    fn a_folder_that_cannot_hold_files_is_an_error() {
        let missing = std::path::Path::new("/nonexistent/wavetex-scratch");
        assert!(enable(missing, 0).is_err());
    }
}
