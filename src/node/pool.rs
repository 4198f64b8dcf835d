//! sailtow's iceoryx2 service variant: `ipc::Service`'s building blocks
//! with a pooled shared-state policy, so a steady-state tick allocates
//! nothing.
//!
//! iceoryx2 0.10 gives every loaned sample a small reference-counted shared
//! state (`ArcSyncPolicy::new`, one heap allocation per `loan_uninit` and per
//! `send_copy`). `ipc::Service` backs it with an `Rc`. [`Service`] is the same
//! service in every other respect (same shared-memory, connection, event,
//! storage and monitoring types, so it talks to `ipc::Service` processes,
//! the Python sail included) but backs the shared state with [`Pooled`]: a
//! single-threaded reference count whose blocks come from a per-thread free
//! list. The first loans allocate; once a block is returned it is reused, so
//! from then on publishing allocates nothing.
//!
//! The policy is a library-provided extension point: `Service` is a public
//! trait whose associated types choose these building blocks. Implementing
//! it needs the (hidden) `ServiceInternal` marker, whose methods all have
//! defaults; `iceoryx2` is pinned to `=0.10.0` so that cannot shift under us.

use core::cell::Cell;
use core::fmt::Debug;
use core::marker::PhantomData;
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use std::alloc::{Layout, alloc, dealloc};

/// How many block sizes a thread's pool keeps apart.
const CLASSES: usize = 8;
/// How many free blocks of one size a thread keeps; beyond that they go
/// back to the system allocator.
const KEEP_PER_CLASS: usize = 64;

/// Free blocks of one (size, align).
struct Class {
    size: Cell<usize>,
    align: Cell<usize>,
    /// Intrusive list: a free block's first word points at the next one.
    head: Cell<*mut u8>,
    len: Cell<usize>,
}

struct Pool {
    classes: [Class; CLASSES],
}

impl Pool {
    const fn new() -> Self {
        Self {
            classes: [const {
                Class {
                    size: Cell::new(0),
                    align: Cell::new(0),
                    head: Cell::new(core::ptr::null_mut()),
                    len: Cell::new(0),
                }
            }; CLASSES],
        }
    }

    fn class_of(&self, l: Layout) -> Option<&Class> {
        self.classes.iter().find(|c| c.size.get() == l.size() && c.align.get() == l.align())
    }

    fn take(&self, l: Layout) -> Option<NonNull<u8>> {
        let c = self.class_of(l)?;
        let block = NonNull::new(c.head.get())?;
        // SAFETY: a free block of this class holds the next pointer in its
        // first word (blocks are at least a word long and word-aligned).
        c.head.set(unsafe { block.as_ptr().cast::<*mut u8>().read() });
        c.len.set(c.len.get() - 1);
        Some(block)
    }

    /// Keep `block` for reuse; false when this size has no room (the caller
    /// frees it).
    fn give(&self, block: NonNull<u8>, l: Layout) -> bool {
        let c = match self.class_of(l) {
            Some(c) => c,
            None => match self.classes.iter().find(|c| c.size.get() == 0) {
                Some(c) => {
                    c.size.set(l.size());
                    c.align.set(l.align());
                    c
                }
                None => return false,
            },
        };
        if c.len.get() >= KEEP_PER_CLASS {
            return false;
        }
        // SAFETY: the block is ours (no live value), at least a word long
        // and word-aligned (see `Inner`).
        unsafe { block.as_ptr().cast::<*mut u8>().write(c.head.get()) };
        c.head.set(block.as_ptr());
        c.len.set(c.len.get() + 1);
        true
    }

    fn free_blocks(&self) -> usize {
        self.classes.iter().map(|c| c.len.get()).sum()
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        for c in &self.classes {
            if c.size.get() == 0 {
                continue;
            }
            let l = Layout::from_size_align(c.size.get(), c.align.get()).expect("a layout the pool was given");
            while let Some(b) = self.take(l) {
                // SAFETY: allocated with this layout by `Pooled::new`.
                unsafe { dealloc(b.as_ptr(), l) };
            }
        }
    }
}

thread_local! {
    static POOL: Pool = const { Pool::new() };
}

fn take_block(l: Layout) -> Option<NonNull<u8>> {
    POOL.try_with(|p| p.take(l)).ok().flatten()
}

fn release_block(block: NonNull<u8>, l: Layout) {
    // After the thread's pool is gone (thread exit), free directly.
    if !POOL.try_with(|p| p.give(block, l)).unwrap_or(false) {
        // SAFETY: allocated with this layout by `Pooled::new`.
        unsafe { dealloc(block.as_ptr(), l) };
    }
}

/// Free blocks this thread's pool holds (for tests and diagnostics).
#[must_use]
pub fn pooled_free_blocks() -> usize {
    POOL.try_with(Pool::free_blocks).unwrap_or(0)
}

/// The block: a count and the value. `repr(C)` with a leading `usize`, so a
/// block is at least a word long and word-aligned (the free list needs it).
#[repr(C)]
struct Inner<T> {
    strong: Cell<usize>,
    value: T,
}

/// A single-threaded shared value whose memory comes from this thread's
/// pool: `Rc` semantics (clone shares, the last drop drops the value), but
/// the block is reused by the next [`ArcSyncPolicy::new`] of the same size.
/// Neither `Send` nor `Sync`, like `ipc::Service`'s policy.
pub struct Pooled<T: Send + Debug + Abandonable> {
    ptr: NonNull<Inner<T>>,
    _owns: PhantomData<Inner<T>>,
    _single_threaded: PhantomData<*const ()>,
}

impl<T: Send + Debug + Abandonable> Pooled<T> {
    fn inner(&self) -> &Inner<T> {
        // SAFETY: ptr is a live block while any handle exists.
        unsafe { self.ptr.as_ref() }
    }

    /// How many handles share the value.
    #[must_use]
    pub fn handles(&self) -> usize {
        self.inner().strong.get()
    }
}

impl<T: Send + Debug + Abandonable> Debug for Pooled<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Pooled").field("value", &self.inner().value).finish()
    }
}

impl<T: Send + Debug + Abandonable> Clone for Pooled<T> {
    fn clone(&self) -> Self {
        let s = &self.inner().strong;
        s.set(s.get() + 1);
        Self { ptr: self.ptr, _owns: PhantomData, _single_threaded: PhantomData }
    }
}

impl<T: Send + Debug + Abandonable> Drop for Pooled<T> {
    fn drop(&mut self) {
        let s = &self.inner().strong;
        let left = s.get() - 1;
        s.set(left);
        if left == 0 {
            let p = self.ptr.as_ptr();
            // SAFETY: the last handle: drop the value once, then hand the
            // block back; nothing refers to it any more.
            unsafe { core::ptr::drop_in_place(core::ptr::addr_of_mut!((*p).value)) };
            release_block(self.ptr.cast(), Layout::new::<Inner<T>>());
        }
    }
}

impl<T: Send + Debug + Abandonable> Abandonable for Pooled<T> {
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // SAFETY (all three): `this` points at a live handle (the trait's
        // contract); a sole handle abandons the value in place and hands
        // the block back without dropping the value; a shared one is just
        // released.
        let handle = unsafe { this.as_ref() };
        if handle.handles() == 1 {
            let p = handle.ptr.as_ptr();
            unsafe { T::abandon_in_place(NonNull::new_unchecked(core::ptr::addr_of_mut!((*p).value))) };
            handle.inner().strong.set(0);
            release_block(handle.ptr.cast(), Layout::new::<Inner<T>>());
        } else {
            unsafe { core::ptr::drop_in_place(this.as_ptr()) };
        }
    }
}

/// Access to a [`Pooled`] value, borrowed from the handle.
pub struct Guard<'parent, T> {
    value: &'parent T,
}

impl<T> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.value
    }
}

impl<'parent, T: Send + Abandonable> LockGuard<'parent, T> for Guard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for Pooled<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let l = Layout::new::<Inner<T>>();
        // SAFETY: the layout is non-zero (it holds a usize).
        let block = take_block(l)
            .or_else(|| NonNull::new(unsafe { alloc(l) }))
            .ok_or(ArcSyncPolicyCreationError::InsufficientResources)?;
        let ptr = block.cast::<Inner<T>>();
        // SAFETY: a free block of Inner<T>'s layout.
        unsafe { ptr.as_ptr().write(Inner { strong: Cell::new(1), value }) };
        Ok(Self { ptr, _owns: PhantomData, _single_threaded: PhantomData })
    }

    fn lock(&self) -> Guard<'_, T> {
        Guard { value: &self.inner().value }
    }
}

/// The iceoryx2 service variant every sailtow process uses: exactly
/// `ipc::Service` except for the shared-state policy ([`Pooled`]).
#[derive(Debug, Clone)]
pub struct Service {}

impl iceoryx2::service::Service for Service {
    type StaticStorage = iceoryx2_cal::static_storage::recommended::Ipc;
    type ConfigSerializer = iceoryx2_cal::serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        iceoryx2_cal::dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = iceoryx2_cal::bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        iceoryx2_cal::dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = iceoryx2_cal::hash::recommended::Recommended;
    type SharedMemory = iceoryx2_cal::shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = iceoryx2_cal::resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = iceoryx2_cal::zero_copy_connection::recommended::Ipc;
    type Event = iceoryx2_cal::event::recommended::Ipc;
    type Monitoring = iceoryx2_cal::monitoring::recommended::Ipc;
    type Reactor = iceoryx2_cal::reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = Pooled<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        iceoryx2_cal::dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = iceoryx2_cal::shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<Service> for Service {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    /// A value that records its drop and its abandonment.
    #[derive(Debug)]
    struct Probe {
        id: u64,
        log: Rc<RefCell<Vec<String>>>,
    }
    // SAFETY (test only): each test uses a Probe on one thread.
    unsafe impl Send for Probe {}
    impl Drop for Probe {
        fn drop(&mut self) {
            self.log.borrow_mut().push(format!("drop {}", self.id));
        }
    }
    impl Abandonable for Probe {
        unsafe fn abandon_in_place(this: NonNull<Self>) {
            let p = unsafe { this.as_ref() };
            p.log.borrow_mut().push(format!("abandon {}", p.id));
        }
    }

    fn probe(id: u64, log: &Rc<RefCell<Vec<String>>>) -> Probe {
        Probe { id, log: log.clone() }
    }

    #[test]
    fn clones_share_the_value_and_the_last_drop_drops_it_once() {
        let log = Rc::new(RefCell::new(Vec::new()));
        let a = Pooled::new(probe(1, &log)).unwrap();
        let b = a.clone();
        let c = b.clone();
        assert_eq!(a.handles(), 3);
        assert_eq!(a.lock().id, 1);
        assert!(core::ptr::eq(&*a.lock(), &*c.lock()));
        drop(a);
        drop(c);
        assert!(log.borrow().is_empty());
        assert_eq!(b.handles(), 1);
        drop(b);
        assert_eq!(*log.borrow(), vec!["drop 1".to_string()]);
    }

    #[test]
    fn a_returned_block_is_reused_by_the_next_value_of_its_size() {
        let log = Rc::new(RefCell::new(Vec::new()));
        let before = pooled_free_blocks();
        let a = Pooled::new(probe(1, &log)).unwrap();
        let addr = a.ptr.as_ptr() as usize;
        drop(a);
        assert_eq!(pooled_free_blocks(), before + 1);
        let b = Pooled::new(probe(2, &log)).unwrap();
        assert_eq!(b.ptr.as_ptr() as usize, addr, "the freed block comes back");
        assert_eq!(pooled_free_blocks(), before);
        assert_eq!(b.lock().id, 2);
        // A second live value needs a block of its own.
        let c = Pooled::new(probe(3, &log)).unwrap();
        assert_ne!(c.ptr.as_ptr() as usize, addr);
        drop((b, c));
        assert_eq!(*log.borrow(), vec!["drop 1", "drop 2", "drop 3"]);
    }

    #[test]
    fn a_class_keeps_at_most_its_share_of_free_blocks() {
        let log = Rc::new(RefCell::new(Vec::new()));
        let many: Vec<_> = (0..(KEEP_PER_CLASS as u64 + 10)).map(|i| Pooled::new(probe(i, &log)).unwrap()).collect();
        let before = pooled_free_blocks();
        drop(many);
        assert!(pooled_free_blocks() - before <= KEEP_PER_CLASS);
        assert_eq!(log.borrow().len(), KEEP_PER_CLASS + 10);
    }

    #[test]
    fn abandoning_the_sole_handle_abandons_the_value_without_dropping_it() {
        let log = Rc::new(RefCell::new(Vec::new()));
        let a = Pooled::new(probe(7, &log)).unwrap();
        a.abandon();
        assert_eq!(*log.borrow(), vec!["abandon 7".to_string()]);
        let shared = Pooled::new(probe(8, &log)).unwrap();
        let other = shared.clone();
        shared.abandon();
        assert_eq!(other.handles(), 1, "a shared handle is only released");
        drop(other);
        assert_eq!(*log.borrow(), vec!["abandon 7".to_string(), "drop 8".to_string()]);
    }
}
