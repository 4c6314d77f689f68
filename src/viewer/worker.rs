//! The viewer's worker threads (loading a case, compiling and building a
//! structural edit, casting a pick): spawned below the UI thread's
//! priority, so that where cores are few — two, with a software GPU whose
//! rasterizer threads need them for the frame being drawn — a background
//! job takes the time the UI thread and the GPU leave over instead of
//! stretching the UI frames it overlaps.

/// Runs `job` on a new thread at a lower scheduling priority (Linux: nice
/// +10 for that thread; elsewhere the default priority).
pub fn spawn(job: impl FnOnce() + Send + 'static) {
    std::thread::spawn(move || {
        lower_priority();
        job();
    });
}

#[cfg(target_os = "linux")]
fn lower_priority() {
    // Linux keeps a nice value per thread: PRIO_PROCESS with the thread's
    // own id changes only this thread. A failure (a sandbox refusing it)
    // leaves the default priority, which is only slower.
    // SAFETY: gettid and setpriority take plain integers and touch no memory of ours.
    unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 10);
    }
}

#[cfg(not(target_os = "linux"))]
fn lower_priority() {}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    /// The worker's nice value is above the spawning thread's.
    #[test]
    fn a_worker_runs_below_the_spawning_threads_priority() {
        // SAFETY: as in `lower_priority`; getpriority reads an integer.
        let nice = || unsafe {
            *libc::__errno_location() = 0;
            libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t)
        };
        let mine = nice();
        let (tx, rx) = std::sync::mpsc::channel();
        super::spawn(move || {
            let _ = tx.send(nice());
        });
        let theirs = rx.recv().unwrap();
        assert_eq!(theirs, (mine + 10).min(19), "worker nice {theirs}, spawner {mine}");
    }
}
