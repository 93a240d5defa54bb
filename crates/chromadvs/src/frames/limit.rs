//! A frame source wrapper that ends its input after a given duration (`--duration` on a file).

use super::{Frame, FrameSource};
use crate::error::Result;

/// Stops a file input after `limit_s` seconds (`--duration` on a file).
pub struct Limited {
    inner: Box<dyn FrameSource>,
    limit_s: f64,
    t0: Option<f64>,
    done: bool,
}

impl Limited {
    /// Wraps `inner`, ending it after `limit_s` seconds from its first frame.
    pub fn new(inner: Box<dyn FrameSource>, limit_s: f64) -> Limited {
        Limited {
            inner,
            limit_s,
            t0: None,
            done: false,
        }
    }
}

impl FrameSource for Limited {
    fn size(&self) -> (usize, usize) {
        self.inner.size()
    }

    fn len_hint(&self) -> Option<usize> {
        None
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.done {
            return Ok(None);
        }
        let Some(f) = self.inner.next_frame()? else {
            self.done = true;
            return Ok(None);
        };
        let t0 = *self.t0.get_or_insert(f.t_s);
        if f.t_s - t0 > self.limit_s + 1e-9 {
            self.done = true;
            return Ok(None);
        }
        Ok(Some(f))
    }

    fn describe(&self) -> String {
        format!("{}, first {} s", self.inner.describe(), self.limit_s)
    }
}
