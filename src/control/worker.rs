//! A helper thread that its owner joins: training's forward draws and
//! validations run on such threads beside the epochs.

use std::thread::JoinHandle;

/// A thread joined when dropped, so that it never outlives its owner.
/// A panic in the thread is raised again by [`Worker::join`].
///
/// The thread's channel must close before the `Worker` drops, or the join
/// waits forever. So the owner declares its channel end before the
/// `Worker` field: Rust drops fields in declaration order.
pub(crate) struct Worker<T> {
    handle: Option<JoinHandle<T>>,
}

impl<T: Send + 'static> Worker<T> {
    /// Run `work` on a thread of its own.
    pub fn spawn(work: impl FnOnce() -> T + Send + 'static) -> Self {
        Self {
            handle: Some(std::thread::spawn(work)),
        }
    }
}

impl<T> Worker<T> {
    /// Wait for the thread and return its result, or raise its panic again.
    /// Call it once only.
    pub fn join(&mut self) -> T {
        let handle = self.handle.take().expect("a worker is joined once");
        handle
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    }
}

impl<T> Drop for Worker<T> {
    fn drop(&mut self) {
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}
