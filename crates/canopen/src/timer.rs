//! Fixed-capacity plumbing shared by the state machines: an enum-indexed timer table (after
//! quinn-proto's `TimerTable`) and a bounded queue push that keeps the newest items.
//!
//! Nothing here allocates; every table and queue is sized at compile time.

use core::marker::PhantomData;

use heapless::Deque;

use crate::time::Instant;

/// A timer kind: an enum whose variants index a [`TimerTable`].
pub(crate) trait TimerKind: Copy + Eq + core::fmt::Debug + 'static {
    /// Every variant, in index order.
    const ALL: &'static [Self];
    /// The slot of this timer in the table (`0..ALL.len()`).
    fn index(self) -> usize;
}

/// One optional deadline per timer kind; `next()` is the minimum over the slots.
#[derive(Debug, Clone)]
pub(crate) struct TimerTable<K, const N: usize> {
    deadlines: [Option<Instant>; N],
    kind: PhantomData<K>,
}

impl<K: TimerKind, const N: usize> TimerTable<K, N> {
    pub(crate) const fn new() -> Self {
        assert!(
            K::ALL.len() == N,
            "timer table size must equal the number of timer kinds"
        );
        Self {
            deadlines: [None; N],
            kind: PhantomData,
        }
    }

    /// Arm (or re-arm) `timer` to fire at `at`.
    pub(crate) fn set(&mut self, timer: K, at: Instant) {
        self.deadlines[timer.index()] = Some(at);
    }

    pub(crate) fn stop(&mut self, timer: K) {
        self.deadlines[timer.index()] = None;
    }

    pub(crate) fn get(&self, timer: K) -> Option<Instant> {
        self.deadlines[timer.index()]
    }

    pub(crate) fn is_armed(&self, timer: K) -> bool {
        self.deadlines[timer.index()].is_some()
    }

    /// If `timer` is due at `now`, disarm it and return true.
    pub(crate) fn take_if_expired(&mut self, timer: K, now: Instant) -> bool {
        match self.deadlines[timer.index()] {
            Some(at) if at <= now => {
                self.deadlines[timer.index()] = None;
                true
            }
            _ => false,
        }
    }

    /// The earliest armed deadline.
    pub(crate) fn next(&self) -> Option<Instant> {
        self.deadlines.iter().flatten().min().copied()
    }
}

/// Push `item`; if the queue is full, drop its oldest item first. Returns false when an item
/// was dropped.
pub(crate) fn push_evicting<T, const N: usize>(queue: &mut Deque<T, N>, item: T) -> bool {
    match queue.push_back(item) {
        Ok(()) => true,
        Err(item) => {
            queue.pop_front();
            let _ = queue.push_back(item);
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum T {
        A,
        B,
    }
    impl TimerKind for T {
        const ALL: &'static [Self] = &[T::A, T::B];
        fn index(self) -> usize {
            self as usize
        }
    }

    #[test]
    fn next_is_the_minimum_and_expiry_disarms() {
        let mut t = TimerTable::<T, 2>::new();
        assert_eq!(t.next(), None);
        t.set(T::A, Instant::from_millis(5));
        t.set(T::B, Instant::from_millis(3));
        assert_eq!(t.next(), Some(Instant::from_millis(3)));
        assert!(!t.take_if_expired(T::A, Instant::from_millis(4)));
        assert!(t.take_if_expired(T::B, Instant::from_millis(4)));
        assert!(!t.is_armed(T::B));
        assert_eq!(t.next(), Some(Instant::from_millis(5)));
        t.stop(T::A);
        assert_eq!(t.get(T::A), None);
    }

    #[test]
    fn evicting_push_keeps_the_newest() {
        let mut q: Deque<u8, 2> = Deque::new();
        assert!(push_evicting(&mut q, 1));
        assert!(push_evicting(&mut q, 2));
        assert!(!push_evicting(&mut q, 3));
        assert_eq!(q.pop_front(), Some(2));
        assert_eq!(q.pop_front(), Some(3));
    }
}
