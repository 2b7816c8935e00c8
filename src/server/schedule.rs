//! The model's cores shared fairly between clients. Every part of a model step (at most
//! [`MAX_ROWS_PER_TURN`] rows) waits for a core, and a core that comes free goes to the waiting
//! client that has been served the fewest rows (start-time fair queueing, rows as the cost). A
//! client that sends worst-case frames as fast as it can so delays another by the parts in
//! progress, not by its frames; a client that comes back after a pause starts level with the
//! others instead of with the credit of its pause.
//!
//! While other clients have frames in the model, a client runs at most its share of the cores
//! at once (`cores − others`, at least one): a client with many frames in flight cannot hold
//! every core while another's frame is between two of its steps, so that frame's next part
//! finds a core instead of waiting out a turn on each of its steps. Alone, a client may use
//! every core.
//!
//! A frame's thread keeps the core of its last part for the work that follows (the rollout's
//! bookkeeping between steps, the answer) until it asks for its next part or waits for another
//! frame: every frame's work, not only its model's, runs on the cores this book hands out, so
//! no more threads than cores compete for the CPUs, and a robot's frame does not share its
//! core with the bookkeeping of another client's frames (which the OS would interleave with
//! it, at a cost the turns never saw).

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use tokio_util::sync::CancellationToken;
use tpose_core::error::{Error, Result};
use tpose_core::model::Cores;

/// The most rows one turn on a core takes: about 0.6 ms of the one-layer default model on one
/// core of an AMD EPYC (2 ms of the three-layer one), so that a worst-case frame of another
/// client holds a core that long at a time, where a well-behaved frame's step is 400 rows.
pub const MAX_ROWS_PER_TURN: usize = 256;

/// How often a part that waits for a core looks whether its stream has ended. Every waiting
/// part is a thread (a fleet of 200 robots under load: 200), so this sets a floor of wake-ups
/// that take the book's lock: at 10 ms they were 20 000 a second, most of the server's context
/// switches. A part also looks when its turn comes, so a cancelled one never runs; the poll
/// only bounds how long an ended stream's part keeps its place in the queue.
const CANCEL_POLL: Duration = Duration::from_millis(250);

/// The cores, and who waits for them.
#[derive(Debug)]
pub struct FairCores {
    cores: usize,
    book: Mutex<Book>,
    /// Frames in the model now: a frame splits its steps over idle cores only while fewer
    /// frames than cores are in (under load every core already has a frame of its own, and
    /// splitting would only add hand-overs).
    frames: AtomicUsize,
}

#[derive(Debug, Default)]
struct Book {
    free: usize,
    /// The start tag of the part served last: where a client that was idle starts again.
    clock: u64,
    next_ticket: u64,
    waiting: usize,
    /// Clients with a frame in the model now.
    active: usize,
    cores: usize,
    clients: HashMap<Arc<str>, Account>,
    /// The clients with a part waiting, so that choosing the next part looks at those few
    /// (at most one per thread of frames' work) and not at every client the server has seen.
    queued: Vec<Arc<str>>,
}

/// One client's place in the queue.
#[derive(Debug, Default)]
struct Account {
    /// Rows served to this client (in the clock's terms).
    served: u64,
    running: usize,
    /// Frames of this client in the model now (not those waiting aside for a batch's leader).
    frames: usize,
    /// Tickets in order, each with what wakes its waiter: a core that comes free wakes the one
    /// part it goes to, not every waiter (waking all cost more than the model under load).
    waiting: VecDeque<(u64, Arc<Condvar>)>,
}

impl Book {
    /// The part a free core goes to next: the front ticket of the client served least.
    fn next(&self) -> Option<(u64, &Arc<Condvar>)> {
        self.front().map(|(t, cv, _)| (t, cv))
    }

    /// [`Book::next`], with whose part it is.
    fn front(&self) -> Option<(u64, &Arc<Condvar>, &Arc<str>)> {
        self.queued
            .iter()
            .filter_map(|c| self.clients.get(c).map(|a| (c, a)))
            .filter(|(_, a)| a.running < self.share(a))
            .filter_map(|(c, a)| a.waiting.front().map(|(t, cv)| ((a.served, *t), cv, c)))
            .min_by_key(|(key, ..)| *key)
            .map(|((_, t), cv, c)| (t, cv, c))
    }

    /// Takes `client` off [`Book::queued`] once it has no part waiting.
    fn dequeue_if_done(&mut self, client: &str) {
        if self
            .clients
            .get(client)
            .is_none_or(|a| a.waiting.is_empty())
        {
            self.queued.retain(|c| &**c != client);
        }
    }

    /// The most parts `a` may run at once: every core alone, else the cores less one for each
    /// other client with a frame in the model, at least one.
    fn share(&self, a: &Account) -> usize {
        let others = self.active.saturating_sub(usize::from(a.frames > 0));
        self.cores.saturating_sub(others).max(1)
    }

    /// Counts a frame of `client` into (`+1`) or out of the model, and wakes the part a
    /// core now goes to (a client's share grows when another's frame leaves).
    fn count_frame(&mut self, client: &Arc<str>, into: bool) {
        let a = self.clients.entry(client.clone()).or_default();
        let was = a.frames > 0;
        a.frames = if into {
            a.frames + 1
        } else {
            a.frames.saturating_sub(1)
        };
        match (was, a.frames > 0) {
            (false, true) => self.active += 1,
            (true, false) => self.active = self.active.saturating_sub(1),
            _ => {}
        }
        self.wake_next();
    }

    /// Whether a part of a client other than `client` waits for a core it would get now were
    /// one free.
    fn others_wait(&self, client: &str) -> bool {
        self.free == 0 && self.front().is_some_and(|(.., c)| &**c != client)
    }

    /// Whether `ticket` is the one a free core goes to now.
    fn is_next(&self, ticket: u64) -> bool {
        self.free > 0 && self.next().is_some_and(|(t, _)| t == ticket)
    }

    /// Wakes the part a free core goes to, if a core is free.
    fn wake_next(&self) {
        if self.free > 0
            && let Some((_, cv)) = self.next()
        {
            cv.notify_one();
        }
    }

    fn withdraw(&mut self, client: &str, ticket: u64) {
        if let Some(a) = self.clients.get_mut(client) {
            a.waiting.retain(|(t, _)| *t != ticket);
        }
        self.dequeue_if_done(client);
        self.waiting = self.waiting.saturating_sub(1);
    }
}

/// A core held; given back on drop (a panic in the work included).
struct Held<'a> {
    cores: &'a FairCores,
    client: &'a Arc<str>,
}

impl Held<'_> {
    /// The core stays taken past this guard: [`FairCores::give_back`] returns it.
    fn keep(self) {
        std::mem::forget(self);
    }
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        self.cores.give_back(self.client);
    }
}

impl FairCores {
    pub fn new(cores: usize) -> Self {
        let cores = cores.max(1);
        FairCores {
            cores,
            book: Mutex::new(Book {
                free: cores,
                cores,
                ..Book::default()
            }),
            frames: AtomicUsize::new(0),
        }
    }

    /// The cores as one frame of `client` sees them, counted in until it drops.
    pub fn frame(&self, client: Arc<str>, cancel: CancellationToken) -> ClientCores<'_> {
        self.count_frame(&client, true);
        ClientCores {
            cores: self,
            client,
            cancel,
            charged: AtomicU64::new(0),
            holds: AtomicBool::new(false),
        }
    }

    /// Counts a frame of `client` into (`true`) or out of the model: in the frames that say
    /// whether steps split, and in the client's share.
    fn count_frame(&self, client: &Arc<str>, into: bool) {
        if into {
            self.frames.fetch_add(1, Ordering::AcqRel);
        } else {
            self.frames.fetch_sub(1, Ordering::AcqRel);
        }
        self.lock().count_frame(client, into);
    }

    /// Moves `rows` already served to `from` onto `to`'s account (a batch's leader billing
    /// another client for its tracks). A client that was idle starts level with the clock
    /// first, as when it asks for a core.
    fn transfer(&self, from: &str, to: &Arc<str>, rows: u64) {
        let mut book = self.lock();
        let clock = book.clock;
        if let Some(a) = book.clients.get_mut(from) {
            a.served = a.served.saturating_sub(rows);
        }
        let account = book.clients.entry(to.clone()).or_default();
        if account.waiting.is_empty() && account.running == 0 {
            account.served = account.served.max(clock);
        }
        account.served = account.served.saturating_add(rows);
    }

    /// Whether a free core would go to `first` no later than to `then`, both asking now.
    fn no_later(&self, first: &str, then: &str) -> bool {
        let book = self.lock();
        let at = |c: &str| {
            book.clients.get(c).map_or(book.clock, |a| {
                if a.waiting.is_empty() && a.running == 0 {
                    a.served.max(book.clock)
                } else {
                    a.served
                }
            })
        };
        at(first) <= at(then)
    }

    /// The work runs outside the lock and never panics while holding it, so a poisoned lock
    /// still holds a consistent book.
    /// Parts waiting for a core now (0: every part that wants one has one).
    pub fn waiting(&self) -> usize {
        self.lock().waiting
    }

    fn lock(&self) -> MutexGuard<'_, Book> {
        self.book.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits for `client`'s turn on a core, for `rows` rows; None when `cancel` fires first.
    fn take<'a>(
        &'a self,
        client: &'a Arc<str>,
        rows: usize,
        cancel: &CancellationToken,
    ) -> Option<Held<'a>> {
        // A part of a frame that nobody waits for does not start, core free or not.
        if cancel.is_cancelled() {
            return None;
        }
        let mut book = self.lock();
        let ticket = book.next_ticket;
        book.next_ticket += 1;
        book.waiting += 1;
        let clock = book.clock;
        let woken = Arc::new(Condvar::new());
        let account = book.clients.entry(client.clone()).or_default();
        let first = account.waiting.is_empty();
        if first && account.running == 0 {
            account.served = account.served.max(clock);
        }
        account.waiting.push_back((ticket, woken.clone()));
        if first {
            book.queued.push(client.clone());
        }
        loop {
            if cancel.is_cancelled() {
                book.withdraw(client, ticket);
                // The part behind this one may now be next.
                book.wake_next();
                return None;
            }
            if book.is_next(ticket) {
                break;
            }
            book = match woken.wait_timeout(book, CANCEL_POLL) {
                Ok((b, _)) => b,
                Err(e) => e.into_inner().0,
            };
        }
        book.free -= 1;
        book.waiting -= 1;
        let account = book.clients.entry(client.clone()).or_default();
        account.waiting.pop_front();
        account.running += 1;
        let start = account.served;
        account.served = start.saturating_add(rows as u64);
        book.clock = book.clock.max(start);
        book.dequeue_if_done(client);
        // Another core may be free for the part behind this one.
        book.wake_next();
        Some(Held {
            cores: self,
            client,
        })
    }

    /// Gives a core of `client`'s back and wakes the part it goes to.
    fn give_back(&self, client: &str) {
        let mut book = self.lock();
        book.free += 1;
        if let Some(a) = book.clients.get_mut(client) {
            a.running = a.running.saturating_sub(1);
        }
        book.wake_next();
    }

    /// Cores that no frame in the model has (the caller's own frame counted in).
    fn idle(&self) -> usize {
        self.cores
            .saturating_sub(self.frames.load(Ordering::Acquire).max(1))
    }
}

/// The cores as one frame of `client` sees them ([`FairCores::frame`]): its parts wait for the
/// client's turn, and stop waiting once `cancel` fires (the stream ended).
#[derive(Debug)]
pub struct ClientCores<'a> {
    cores: &'a FairCores,
    client: Arc<str>,
    cancel: CancellationToken,
    /// Rows this frame's turns have charged its client so far.
    charged: AtomicU64,
    /// Whether the frame keeps a core between its parts ([`Cores::run_held`]).
    holds: AtomicBool,
}

impl ClientCores<'_> {
    /// Counts this frame out of the frames in the model until the guard drops (while it waits
    /// for another frame's work).
    pub fn aside(&self) -> Aside<'_> {
        self.release();
        self.cores.count_frame(&self.client, false);
        Aside(self)
    }

    /// Gives back the core this frame keeps, if it keeps one.
    fn release(&self) {
        if self.holds.swap(false, Ordering::AcqRel) {
            self.cores.give_back(&self.client);
        }
    }

    /// Takes a turn on a core for `rows` and runs `work` on it; `keep`: the core stays the
    /// frame's afterwards. The core kept before is given back first, so a frame never waits
    /// while it keeps one.
    fn turn(&self, rows: usize, work: &mut dyn FnMut(), keep: bool) -> Result<()> {
        self.release();
        let Some(held) = self.cores.take(&self.client, rows, &self.cancel) else {
            return Err(Error::Cancelled("the stream ended".into()));
        };
        self.charged.fetch_add(rows as u64, Ordering::AcqRel);
        work();
        if keep {
            held.keep();
            self.holds.store(true, Ordering::Release);
        }
        Ok(())
    }

    pub fn is_cancelled(&self) -> bool {
        self.cancel.is_cancelled()
    }

    /// Rows this frame's turns have charged its client so far.
    pub fn charged(&self) -> u64 {
        self.charged.load(Ordering::Acquire)
    }

    /// Bills `client` for `rows` this frame's client was charged for (its tracks in a batch
    /// this frame led).
    pub fn bill(&self, client: &Arc<str>, rows: u64) {
        if rows > 0 && **client != *self.client {
            self.cores.transfer(&self.client, client, rows);
        }
    }

    /// Whether the scheduler would serve `client` no later than this frame's client.
    pub fn served_no_later(&self, client: &str) -> bool {
        self.cores.no_later(client, &self.client)
    }
}

/// A frame counted out of the frames in the model ([`ClientCores::aside`]).
#[derive(Debug)]
pub struct Aside<'a>(&'a ClientCores<'a>);

impl Drop for Aside<'_> {
    /// Back in the model, the frame takes a core for what it does next with the rollouts (a
    /// stream that ended meanwhile takes none).
    fn drop(&mut self) {
        self.0.cores.count_frame(&self.0.client, true);
        let _ = self.0.turn(0, &mut || {}, true);
    }
}

impl Drop for ClientCores<'_> {
    fn drop(&mut self) {
        self.release();
        self.cores.count_frame(&self.client, false);
    }
}

impl Cores for ClientCores<'_> {
    fn run(&self, rows: usize, work: &mut dyn FnMut()) -> Result<()> {
        self.turn(rows, work, false)
    }

    fn run_held(&self, rows: usize, work: &mut dyn FnMut()) -> Result<()> {
        self.turn(rows, work, true)
    }

    /// A frame that keeps a core gives it to another client's waiting part and queues for one
    /// again: a long stretch of bookkeeping (a thousand tracks' answers) delays another client
    /// by a piece of it, not by all of it.
    fn checkpoint(&self) {
        if self.holds.load(Ordering::Acquire) && self.cores.lock().others_wait(&self.client) {
            let _ = self.turn(0, &mut || {}, true);
        }
    }

    fn idle(&self) -> usize {
        self.cores.idle()
    }
}

#[cfg(test)]
mod tests;
