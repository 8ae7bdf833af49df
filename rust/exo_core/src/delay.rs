//! A fixed-length transport delay on a sampled signal (ring buffer, no allocation per sample).

/// Delays a signal by a whole number of samples.
#[derive(Debug, Clone)]
pub struct DelayLine {
    buffer: Vec<f64>,
    head: usize,
}

impl DelayLine {
    /// A delay of `samples` samples, initially holding `initial`.
    pub fn new(samples: usize, initial: f64) -> Self {
        Self {
            buffer: vec![initial; samples],
            head: 0,
        }
    }

    /// Changes the length (allocates only when it grows) and fills with `value`.
    pub fn reset(&mut self, samples: usize, value: f64) {
        self.buffer.clear();
        self.buffer.resize(samples, value);
        self.head = 0;
    }

    /// Pushes `input` and returns the value pushed `samples` calls ago (`input` itself for a zero delay).
    #[inline]
    pub fn push(&mut self, input: f64) -> f64 {
        if self.buffer.is_empty() {
            return input;
        }
        let out = std::mem::replace(&mut self.buffer[self.head], input);
        self.head += 1;
        if self.head == self.buffer.len() {
            self.head = 0;
        }
        out
    }

    /// Length in samples.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether the delay is zero.
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }
}

/// Number of samples of period `dt` closest to the delay `seconds`.
pub fn delay_samples(seconds: f64, dt: f64) -> usize {
    (seconds / dt).round() as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_by_the_requested_count() {
        let mut d = DelayLine::new(3, 0.0);
        let out: Vec<f64> = (1..=6).map(|i| d.push(i as f64)).collect();
        assert_eq!(out, vec![0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        let mut z = DelayLine::new(0, 0.0);
        assert_eq!(z.push(5.0), 5.0);
    }
}
