//! Read-ahead for frame sources whose frames can be made independently of each other (decoded
//! from their own files, rendered from a formula): up to a window of frames are made in parallel
//! on the rayon pool while the reader takes them in order, so making frames overlaps with the
//! simulator's work and memory stays bounded by the window.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::time::Duration;

use crate::error::{Error, Result};
use crate::frames::Frame;

/// A frame being made on the rayon pool.
type Pending = mpsc::Receiver<Result<Frame>>;

/// Frames `0..total` made ahead of the reader, at most `window` at a time.
pub(crate) struct ReadAhead {
    window: usize,
    total: usize,
    /// Index of the next frame to start making.
    next_spawn: usize,
    pending: VecDeque<Pending>,
}

impl ReadAhead {
    /// Read-ahead of frames `0..total`, `2 ×` the rayon pool's threads at a time.
    pub fn new(total: usize) -> ReadAhead {
        ReadAhead {
            window: 2 * rayon::current_num_threads(),
            total,
            next_spawn: 0,
            pending: VecDeque::new(),
        }
    }

    /// Sets the window: up to `n` frames are made ahead; `0` makes none ahead, and
    /// [`ReadAhead::next`] then makes each frame in the caller's thread.
    pub fn set_window(&mut self, n: usize) {
        self.window = n;
    }

    /// Frame `index` (which must be the one after the last taken): from the queue, after starting
    /// to make the frames up to the window ahead with `make(i)`, the job that makes frame i.
    pub fn next<J>(&mut self, index: usize, make: impl Fn(usize) -> J) -> Result<Frame>
    where
        J: FnOnce() -> Result<Frame> + Send + 'static,
    {
        if self.window == 0 {
            self.next_spawn = index + 1;
            return make(index)();
        }
        self.spawn_up_to_window(&make);
        let rx = self.pending.pop_front().expect("a pending frame for the next index");
        let frame = wait(&rx);
        self.spawn_up_to_window(&make);
        frame
    }

    /// Forgets the frames being made (after an error, when no more will be read).
    pub fn clear(&mut self) {
        self.pending.clear();
    }

    fn spawn_up_to_window<J>(&mut self, make: &impl Fn(usize) -> J)
    where
        J: FnOnce() -> Result<Frame> + Send + 'static,
    {
        while self.pending.len() < self.window && self.next_spawn < self.total {
            let (tx, rx) = mpsc::sync_channel(1);
            let job = make(self.next_spawn);
            rayon::spawn(move || {
                let _ = tx.send(job());
            });
            self.pending.push_back(rx);
            self.next_spawn += 1;
        }
    }
}

/// Waits for a frame, helping the rayon pool when called from one of its threads (so a full pool
/// can never deadlock on its own queue).
fn wait(rx: &Pending) -> Result<Frame> {
    let ended = || Error::External("frame task ended without a result".into());
    let in_pool = rayon::current_thread_index().is_some();
    loop {
        match rx.try_recv() {
            Ok(r) => return r,
            Err(mpsc::TryRecvError::Disconnected) => return Err(ended()),
            Err(mpsc::TryRecvError::Empty) => {}
        }
        if !in_pool {
            return rx.recv().unwrap_or_else(|_| Err(ended()));
        }
        if let Some(rayon::Yield::Executed) = rayon::yield_now() {
            continue;
        }
        match rx.recv_timeout(Duration::from_millis(1)) {
            Ok(r) => return r,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => return Err(ended()),
        }
    }
}
