//! Native crashes, reported. A stage that faults inside native code (MuJoCo, Mesa's software
//! rasteriser, ONNX Runtime, OpenCV) is killed by SIGSEGV, SIGBUS, SIGILL or SIGFPE and, left
//! alone, says nothing: its log just stops, and the supervisor can only say "signal 11". With
//! [`install`], the faulting thread writes to stderr (the stage's log) first:
//!
//! ```text
//! arm-bridge: fatal signal SIGSEGV (invalid memory access) in thread 'render': address 0x10, instruction 0x7f3a…
//! backtrace:
//!   0: lp_rast_shade_tile
//!         at ../src/gallium/drivers/llvmpipe/lp_rast.c:425
//!   …
//! arm-bridge: crashed with SIGSEGV in thread 'render' at libgallium-24.2.so(lp_rast_shade_tile+0x3c); the backtrace is above
//! ```
//!
//! then dies of the same signal (the supervisor still sees how it died, and a core dump, where
//! enabled, still shows the crash). The last line is the one-line summary the supervisor shows
//! as the stage's last error.
//!
//! Resolving symbols reads debug information and allocates, which a process that may have
//! crashed inside `malloc` must not risk: the handler collects the return addresses
//! (glibc's `backtrace`, loaded beforehand), prints them raw (`backtrace_symbols_fd`, which
//! does not allocate), and resolves them in a forked copy of the process that it kills after
//! [`RESOLVE_TIMEOUT_MS`] if it hangs.

use std::ffi::{c_int, c_void, CStr};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// The signals that mean the process faulted.
const FATAL: [c_int; 4] = [libc::SIGSEGV, libc::SIGBUS, libc::SIGILL, libc::SIGFPE];

/// How long the forked copy may take to resolve the backtrace's symbols, milliseconds.
pub const RESOLVE_TIMEOUT_MS: u64 = 5000;

/// What a report's first line holds after the program's name (then the signal's name).
pub const HEADER_MARK: &str = ": fatal signal SIG";

/// What a report's last line, its one-line summary, holds after the program's name.
pub const SUMMARY_MARK: &str = ": crashed with SIG";

/// Frames of the backtrace, at most.
const MAX_FRAMES: usize = 64;

static PROGRAM: OnceLock<String> = OnceLock::new();
static PREVIOUS: OnceLock<Vec<(c_int, libc::sigaction)>> = OnceLock::new();
static REPORTING: AtomicBool = AtomicBool::new(false);

/// Reports fatal signals of this process as `program` (see the module's documentation). The
/// handlers that were there before (the Rust runtime's stack-overflow report) still run after
/// the report. Calling it again does nothing.
pub fn install(program: &str) {
    if PROGRAM.set(program.to_owned()).is_err() {
        return;
    }
    // glibc loads its unwinder (libgcc_s) on the first call, which allocates: do it now.
    let mut warm = [std::ptr::null_mut::<c_void>(); 4];
    // SAFETY: the buffer holds 4 pointers, as told.
    unsafe { libc::backtrace(warm.as_mut_ptr(), warm.len() as c_int) };
    // The C library binds its call into the dynamic linker (`_dl_find_dso_for_object`, behind
    // `dladdr` and `backtrace_symbols_fd`) lazily, on the first call, and the binding saves the
    // CPU's whole extended state on the stack: on a small signal stack with AVX-512 that
    // overflows, and the process died in the middle of its report. Bind it now.
    // SAFETY: dladdr only fills `info`.
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    unsafe { libc::dladdr(install as *const c_void, &mut info) };
    roomy_signal_stack();
    let mut previous = Vec::new();
    for sig in FATAL {
        // SAFETY: a zeroed sigaction is a valid "no flags, empty mask" value that is then
        // filled in; the handler has the SA_SIGINFO signature.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = handler as extern "C" fn(c_int, *mut libc::siginfo_t, *mut c_void) as usize;
            action.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
            libc::sigemptyset(&mut action.sa_mask);
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, &action, &mut old) == 0 {
                previous.push((sig, old));
            }
        }
    }
    let _ = PREVIOUS.set(previous);
}

/// The signal stack [`install`] gives the thread that calls it (a stage's main thread, where
/// most of its work runs), bytes. The Rust runtime's is 8 KiB, and the kernel's signal frame
/// alone holds the CPU's extended state: 3.4 KB with AVX-512, over 11 KB where AMX tiles are in
/// use, which does not fit, and then the process dies without a word.
pub const SIGNAL_STACK_BYTES: usize = 128 << 10;

/// Gives the calling thread a signal stack of [`SIGNAL_STACK_BYTES`] (and a guard page) unless
/// it has one that large. The memory is never unmapped: the thread may take a signal until it
/// ends, and a stage's main thread ends with the process.
fn roomy_signal_stack() {
    // SAFETY: sigaltstack reads or sets this thread's signal stack; mmap maps fresh anonymous
    // memory that nothing else uses; the stack given lies inside it, above the guard page.
    unsafe {
        let mut current: libc::stack_t = std::mem::zeroed();
        if libc::sigaltstack(std::ptr::null(), &mut current) == 0
            && current.ss_flags & libc::SS_DISABLE == 0
            && current.ss_size >= SIGNAL_STACK_BYTES
        {
            return;
        }
        let page = usize::try_from(libc::sysconf(libc::_SC_PAGESIZE)).unwrap_or(4096);
        let len = SIGNAL_STACK_BYTES + page;
        let base = libc::mmap(
            std::ptr::null_mut(),
            len,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_PRIVATE | libc::MAP_ANONYMOUS | libc::MAP_STACK,
            -1,
            0,
        );
        if base == libc::MAP_FAILED {
            return;
        }
        libc::mprotect(base, page, libc::PROT_NONE);
        let stack = libc::stack_t {
            ss_sp: base.cast::<u8>().add(page).cast(),
            ss_flags: 0,
            ss_size: SIGNAL_STACK_BYTES,
        };
        if libc::sigaltstack(&stack, std::ptr::null_mut()) != 0 {
            libc::munmap(base, len);
        }
    }
}

/// A fixed buffer written with `write!` and flushed to stderr with one `write(2)`: no
/// allocation.
struct Line {
    buf: [u8; 512],
    len: usize,
}

impl Line {
    fn new() -> Self {
        Self {
            buf: [0; 512],
            len: 0,
        }
    }

    fn flush(&mut self) {
        let mut done = 0;
        while done < self.len {
            // SAFETY: writes initialised bytes of our own buffer to stderr.
            let n = unsafe { libc::write(2, self.buf[done..].as_ptr().cast(), self.len - done) };
            if n <= 0 {
                break;
            }
            done += n as usize;
        }
        self.len = 0;
    }
}

impl std::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let n = s.len().min(self.buf.len() - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

/// The signal's name and what it means.
pub fn describe(sig: c_int) -> (&'static str, &'static str) {
    match sig {
        libc::SIGSEGV => ("SIGSEGV", "invalid memory access"),
        libc::SIGBUS => (
            "SIGBUS",
            "bad memory access: a truncated mapped file, misalignment",
        ),
        libc::SIGILL => ("SIGILL", "illegal instruction: a library built for another CPU?"),
        libc::SIGFPE => ("SIGFPE", "arithmetic fault: an integer divided by zero"),
        _ => ("signal", "fatal signal"),
    }
}

/// The faulting instruction's address, from the signal's machine context.
fn instruction(context: *mut c_void) -> usize {
    if context.is_null() {
        return 0;
    }
    let uc = context.cast::<libc::ucontext_t>();
    // SAFETY: the kernel passes a ucontext_t to an SA_SIGINFO handler.
    #[cfg(target_arch = "x86_64")]
    return unsafe { (*uc).uc_mcontext.gregs[libc::REG_RIP as usize] as usize };
    #[cfg(target_arch = "aarch64")]
    return unsafe { (*uc).uc_mcontext.pc as usize };
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        let _ = uc;
        0
    }
}

/// Where an address lies: `library(symbol+0xoffset)`, or `file+0xoffset` in a file without
/// exported symbols there (this program's own code; `addr2line -e` resolves the offset).
fn locate(out: &mut Line, address: usize) {
    // SAFETY: dladdr fills `info` and returns 0 when the address is in no loaded object.
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    if address == 0 || unsafe { libc::dladdr(address as *const c_void, &mut info) } == 0 {
        let _ = write!(out, "{address:#x}");
        return;
    }
    let file = if info.dli_fname.is_null() {
        "?"
    } else {
        // SAFETY: dladdr's names are NUL-terminated strings owned by the dynamic linker.
        let f = unsafe { CStr::from_ptr(info.dli_fname) }.to_str().unwrap_or("?");
        f.rsplit('/').next().unwrap_or(f)
    };
    if info.dli_sname.is_null() {
        let _ = write!(out, "{file}+{:#x}", address.wrapping_sub(info.dli_fbase as usize));
    } else {
        // SAFETY: as above.
        let sym = unsafe { CStr::from_ptr(info.dli_sname) }.to_str().unwrap_or("?");
        let _ = write!(
            out,
            "{file}({sym}+{:#x})",
            address.wrapping_sub(info.dli_saddr as usize)
        );
    }
}

fn thread_name(out: &mut [u8; 32]) -> &str {
    // SAFETY: the buffer is 32 bytes, more than the 16 Linux allows a thread name.
    let ok =
        unsafe { libc::pthread_getname_np(libc::pthread_self(), out.as_mut_ptr().cast(), out.len()) } == 0;
    if !ok {
        return "?";
    }
    let len = out.iter().position(|b| *b == 0).unwrap_or(0);
    std::str::from_utf8(&out[..len]).unwrap_or("?")
}

extern "C" fn handler(sig: c_int, info: *mut libc::siginfo_t, context: *mut c_void) {
    if !REPORTING.swap(true, Ordering::SeqCst) {
        report(sig, info, context);
    }
    // SAFETY: restores an action saved by `install`, or the default one; reads the siginfo
    // the kernel passed.
    unsafe {
        let sent = info.is_null() || (*info).si_code <= 0;
        if sent {
            // Sent with kill(2): nothing faults again on return, so die of it here (the
            // runtime's handler would return and the process run on).
            libc::signal(sig, libc::SIG_DFL);
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, sig);
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
            libc::raise(sig);
            libc::_exit(128 + sig);
        }
        // A fault: hand it to whoever had it before (the Rust runtime tells a stack overflow
        // from other faults), else to its default action; returning re-runs the faulting
        // instruction, which faults again into that handler.
        let previous = PREVIOUS
            .get()
            .and_then(|p| p.iter().find(|(s, _)| *s == sig))
            .map(|(_, a)| *a);
        match previous {
            Some(a) => libc::sigaction(sig, &a, std::ptr::null_mut()),
            None => {
                libc::signal(sig, libc::SIG_DFL);
                0
            }
        };
    }
}

fn report(sig: c_int, info: *mut libc::siginfo_t, context: *mut c_void) {
    let program = PROGRAM.get().map_or("this process", String::as_str);
    let (name, meaning) = describe(sig);
    let mut names = [0u8; 32];
    let thread = thread_name(&mut names);
    // SAFETY: the kernel passes a siginfo_t to an SA_SIGINFO handler.
    let address = if info.is_null() {
        std::ptr::null_mut()
    } else {
        unsafe { (*info).si_addr() }
    };
    let pc = instruction(context);
    let mut line = Line::new();
    // SAFETY: as above; si_pid is meaningful for a signal sent with kill(2) (si_code <= 0).
    let sender = if info.is_null() || unsafe { (*info).si_code } > 0 {
        None
    } else {
        Some(unsafe { (*info).si_pid() })
    };
    let _ = match sender {
        Some(pid) => writeln!(
            line,
            "\n{program}: fatal signal {name} sent by process {pid}, in thread '{thread}' at instruction {pc:#x}"
        ),
        None => writeln!(
            line,
            "\n{program}: fatal signal {name} ({meaning}) in thread '{thread}': address {address:p}, instruction {pc:#x}"
        ),
    };
    line.flush();
    let mut frames = [std::ptr::null_mut::<c_void>(); MAX_FRAMES];
    // SAFETY: the buffer holds MAX_FRAMES pointers, as told.
    let n = unsafe { libc::backtrace(frames.as_mut_ptr(), MAX_FRAMES as c_int) }.max(0) as usize;
    // Start at the faulting instruction: the frames before it are this handler's.
    let start = frames[..n].iter().position(|f| *f as usize == pc).unwrap_or(0);
    let frames = &frames[start..n];
    let _ = writeln!(line, "raw backtrace ({} frames):", frames.len());
    line.flush();
    // SAFETY: `frames` holds that many addresses from `backtrace`.
    unsafe { libc::backtrace_symbols_fd(frames.as_ptr(), frames.len() as c_int, 2) };
    resolve_in_a_copy(
        frames,
        start < n && frames.first().is_some_and(|f| *f as usize == pc),
    );
    let _ = write!(line, "{program}: crashed with {name} in thread '{thread}' at ");
    locate(&mut line, pc);
    let _ = writeln!(line, "; the backtrace is above");
    if crate::report::is_open() {
        report_summary(program, &line.buf[..line.len]);
    }
    line.flush();
}

/// Writes the summary line to the supervisor's report file as a [`crate::report::StageFailure`]
/// of kind crash: JSON built byte by byte with `write(2)`, no allocation.
fn report_summary(program: &str, summary: &[u8]) {
    let raw = crate::report::write_raw;
    let escaped = |bytes: &[u8]| {
        for b in bytes {
            match b {
                b'"' => raw(b"\\\""),
                b'\\' => raw(b"\\\\"),
                0..=0x1f => {}
                _ => raw(std::slice::from_ref(b)),
            }
        }
    };
    raw(b"{\"program\":\"");
    escaped(program.as_bytes());
    raw(b"\",\"kind\":\"crash\",\"message\":\"");
    escaped(summary);
    raw(b"\"}\n");
}

/// Resolves and prints the frames' functions and source lines in a forked copy of the
/// process, waiting at most [`RESOLVE_TIMEOUT_MS`] for it.
fn resolve_in_a_copy(frames: &[*mut c_void], first_is_pc: bool) {
    // SAFETY: fork is async-signal-safe; the child only resolves and prints, then _exits.
    let pid = unsafe { libc::fork() };
    if pid == 0 {
        let addresses: Vec<usize> = frames.iter().map(|f| *f as usize).collect();
        // The signal may run on a small alternate stack: resolve on a thread with room.
        let resolver = std::thread::Builder::new()
            .stack_size(8 << 20)
            .spawn(move || print_resolved(&addresses, first_is_pc));
        if let Ok(t) = resolver {
            let _ = t.join();
        }
        // SAFETY: ends the copy without running anything of the crashed process's.
        unsafe { libc::_exit(0) };
    }
    if pid < 0 {
        return;
    }
    let mut waited_ms = 0;
    loop {
        let mut status = 0;
        // SAFETY: waits for our own child without blocking.
        let r = unsafe { libc::waitpid(pid, &mut status, libc::WNOHANG) };
        if r == pid || r < 0 {
            return;
        }
        if waited_ms >= RESOLVE_TIMEOUT_MS {
            let mut line = Line::new();
            let _ = writeln!(
                line,
                "(resolving the backtrace took over {RESOLVE_TIMEOUT_MS} ms: stopped)"
            );
            line.flush();
            // SAFETY: kills and reaps our own child.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
                libc::waitpid(pid, &mut status, 0);
            }
            return;
        }
        let pause = libc::timespec {
            tv_sec: 0,
            tv_nsec: 10_000_000,
        };
        // SAFETY: sleeps 10 ms.
        unsafe { libc::nanosleep(&pause, std::ptr::null_mut()) };
        waited_ms += 10;
    }
}

fn print_resolved(addresses: &[usize], first_is_pc: bool) {
    use std::io::Write;
    let mut out = String::from("backtrace:\n");
    for (i, a) in addresses.iter().enumerate() {
        // a return address points after its call: look up the call itself
        let ip = if i == 0 && first_is_pc {
            *a
        } else {
            a.saturating_sub(1)
        };
        let mut any = false;
        backtrace::resolve(ip as *mut c_void, |s| {
            any = true;
            let name = s.name().map_or_else(|| "?".to_owned(), |n| n.to_string());
            let _ = writeln!(out, "{i:>4}: {name}");
            if let (Some(f), Some(l)) = (s.filename(), s.lineno()) {
                let _ = writeln!(out, "          at {}:{l}", f.display());
            }
        });
        if !any {
            let mut line = Line::new();
            locate(&mut line, ip);
            let _ = writeln!(out, "{i:>4}: {}", String::from_utf8_lossy(&line.buf[..line.len]));
        }
    }
    let _ = std::io::stderr().write_all(out.as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_are_named_and_explained() {
        assert_eq!(describe(libc::SIGSEGV).0, "SIGSEGV");
        assert!(describe(libc::SIGBUS).1.contains("memory"));
    }

    #[test]
    fn an_address_in_the_c_library_is_located_by_its_symbol() {
        let mut line = Line::new();
        locate(&mut line, libc::write as *const () as usize + 4);
        let s = std::str::from_utf8(&line.buf[..line.len]).unwrap();
        assert!(s.starts_with("libc.so") && s.ends_with("+0x4)"), "{s}");
    }
}
