//! Unit tests of the fair cores: who a free core goes to, shares, kept cores and
//! checkpoints, bills, cancelled parts.

use super::*;
use std::sync::atomic::{AtomicUsize, Ordering};

#[test]
fn a_light_client_goes_before_a_heavy_one() {
    // One core, held by the heavy client; it queues three more parts, then the light client
    // one: the light one is served next, though it asked last.
    let cores = Arc::new(FairCores::new(1));
    let heavy: Arc<str> = "heavy".into();
    let light: Arc<str> = "light".into();
    let never = CancellationToken::new();
    let held = cores.take(&heavy, 2048, &never);
    assert!(held.is_some());
    let order = Arc::new(Mutex::new(Vec::new()));
    let mut threads = Vec::new();
    for (i, who) in [&heavy, &heavy, &heavy, &light].into_iter().enumerate() {
        let (shared, who, order) = (cores.clone(), who.clone(), order.clone());
        threads.push(std::thread::spawn(move || {
            let c = shared.frame(who.clone(), CancellationToken::new());
            let r = c.run(2048, &mut || {
                if let Ok(mut o) = order.lock() {
                    o.push(who.to_string());
                }
            });
            assert!(r.is_ok());
        }));
        // Each waits before the next asks.
        while cores.lock().waiting < i + 1 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    drop(held);
    for t in threads {
        assert!(t.join().is_ok());
    }
    let order = order.lock().map(|o| o.clone()).unwrap_or_default();
    assert_eq!(
        order.first().map(String::as_str),
        Some("light"),
        "{order:?}"
    );
    assert_eq!(order.len(), 4);
}

#[test]
fn a_client_keeps_to_its_share_while_another_has_a_frame_in() {
    // Two cores. While `light` has a frame in the model (between its steps, asking for
    // nothing), `heavy` runs one part at a time; once that frame leaves, two.
    let cores = Arc::new(FairCores::new(2));
    let heavy: Arc<str> = "heavy".into();
    let never = CancellationToken::new();
    let light = cores.frame("light".into(), CancellationToken::new());
    let first = cores.take(&heavy, 10, &never);
    assert!(first.is_some());
    let second = {
        let (shared, heavy) = (cores.clone(), heavy.clone());
        std::thread::spawn(move || {
            let held = shared.take(&heavy, 10, &CancellationToken::new());
            let free = shared.lock().free;
            (held.is_some(), free)
        })
    };
    while cores.lock().waiting == 0 {
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(30));
    assert_eq!(
        cores.lock().free,
        1,
        "a core is kept for the light client's frame"
    );
    assert_eq!(cores.lock().waiting, 1);
    drop(light);
    let r = second.join().ok();
    assert_eq!(
        r,
        Some((true, 0)),
        "alone, the heavy client takes both cores"
    );
    drop(first);
}

#[test]
fn a_frame_keeps_its_core_between_held_parts_and_never_waits_on_it() {
    // One core. A frame's held part keeps the core for what follows: another client's
    // part waits until the frame asks for its next part, waits aside or ends. Asking again
    // while it keeps the core does not wait on itself.
    let cores = Arc::new(FairCores::new(1));
    let (tx, rx) = std::sync::mpsc::channel();
    let frame_side = {
        let shared = cores.clone();
        std::thread::spawn(move || {
            let f = shared.frame("a".into(), CancellationToken::new());
            let ok = f.run_held(10, &mut || {}).is_ok() && f.run_held(10, &mut || {}).is_ok();
            let _ = tx.send((ok, shared.lock().free));
            // Kept until the other client's part has been seen waiting.
            while shared.waiting() == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            std::thread::sleep(Duration::from_millis(20));
            let still = shared.lock().free;
            let aside = f.aside();
            let _ = tx.send((true, still));
            drop(aside);
            let _ = tx.send((true, shared.lock().free));
        })
    };
    let first = rx.recv_timeout(Duration::from_secs(10));
    assert_eq!(
        first.ok(),
        Some((true, 0)),
        "two held parts in a row, the core kept"
    );
    let b: Arc<str> = "b".into();
    let other = cores.take(&b, 10, &CancellationToken::new());
    assert!(
        other.is_some(),
        "the frame gives its core back when it waits aside"
    );
    let kept = rx.recv_timeout(Duration::from_secs(10));
    assert_eq!(kept.ok(), Some((true, 0)), "kept while the frame worked on");
    drop(other);
    let back = rx.recv_timeout(Duration::from_secs(10));
    assert_eq!(
        back.ok(),
        Some((true, 0)),
        "back from aside, it takes a core again"
    );
    assert!(frame_side.join().is_ok());
    assert_eq!(
        cores.lock().free,
        1,
        "a frame that ends gives its core back"
    );
    assert_eq!(cores.lock().waiting, 0);
}

#[test]
fn a_checkpoint_gives_a_kept_core_to_another_clients_waiting_part() {
    // One core kept by frame `a`. With nothing waiting, a checkpoint keeps it; with `b`'s
    // part waiting, `b` runs at the checkpoint and `a` then has its core back.
    let cores = Arc::new(FairCores::new(1));
    let a = cores.frame("a".into(), CancellationToken::new());
    assert!(a.run_held(10, &mut || {}).is_ok());
    a.checkpoint();
    assert_eq!(cores.lock().free, 0, "nobody waits: the core stays");
    let ran = Arc::new(AtomicUsize::new(0));
    let other = {
        let (shared, ran) = (cores.clone(), ran.clone());
        std::thread::spawn(move || {
            let b = shared.frame("b".into(), CancellationToken::new());
            b.run(10, &mut || {
                ran.fetch_add(1, Ordering::SeqCst);
            })
        })
    };
    while cores.waiting() == 0 {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert_eq!(
        ran.load(Ordering::SeqCst),
        0,
        "b waits while a keeps the core"
    );
    a.checkpoint();
    assert_eq!(ran.load(Ordering::SeqCst), 1, "b ran at a's checkpoint");
    assert!(other.join().is_ok_and(|r| r.is_ok()));
    assert_eq!(cores.lock().free, 0, "a keeps its core again");
    drop(a);
    assert_eq!(cores.lock().free, 1);
}

#[test]
fn a_bill_moves_rows_between_accounts() {
    let cores = FairCores::new(1);
    let (a, b): (Arc<str>, Arc<str>) = ("a".into(), "b".into());
    let frame = cores.frame(a.clone(), CancellationToken::new());
    assert!(frame.run(1000, &mut || {}).is_ok());
    assert_eq!(frame.charged(), 1000);
    // Before the bill a is ahead of b in rows served; after it, b by 200.
    assert!(frame.served_no_later(&b));
    frame.bill(&b, 600);
    let book = cores.lock();
    assert_eq!(book.clients.get("a").map(|x| x.served), Some(400));
    assert_eq!(book.clients.get("b").map(|x| x.served), Some(600));
    drop(book);
    assert!(!frame.served_no_later(&b));
    frame.bill(&a, 100);
    assert_eq!(cores.lock().clients.get("a").map(|x| x.served), Some(400));
}

/// Client `b`'s part waits for the one core, which `a` holds, and its stream ends. With
/// `free_at_once`, the core comes free right after, well before the part's next look at its
/// stream; else only once the part has given up. Either way the part does not run, reports
/// it, and leaves nothing behind.
fn a_cancelled_part_stays_unrun(free_at_once: bool) {
    let cores = Arc::new(FairCores::new(1));
    let a: Arc<str> = "a".into();
    let never = CancellationToken::new();
    let held = cores.take(&a, 10, &never);
    let cancel = CancellationToken::new();
    let ran = Arc::new(AtomicUsize::new(0));
    let t = {
        let (shared, ran, cancel) = (cores.clone(), ran.clone(), cancel.clone());
        std::thread::spawn(move || {
            let c = shared.frame("b".into(), cancel);
            c.run(10, &mut || {
                ran.fetch_add(1, Ordering::SeqCst);
            })
        })
    };
    while cores.lock().waiting == 0 {
        std::thread::sleep(Duration::from_millis(1));
    }
    cancel.cancel();
    let held = if free_at_once {
        drop(held);
        None
    } else {
        held
    };
    let r = t.join().map(|r| r.is_err());
    assert_eq!(r.ok(), Some(true), "a cancelled part reports it");
    assert_eq!(ran.load(Ordering::SeqCst), 0);
    drop(held);
    assert_eq!(cores.lock().free, 1, "nothing waits, the core is free");
    assert_eq!(cores.lock().waiting, 0);
}

#[test]
fn a_cancelled_part_does_not_run_and_frees_its_place() {
    a_cancelled_part_stays_unrun(false);
}

#[test]
fn a_part_cancelled_while_it_waits_does_not_run_when_its_turn_comes() {
    a_cancelled_part_stays_unrun(true);
}
