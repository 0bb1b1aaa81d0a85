//! The hot place models: a fixed number of slots, each a ready-to-score [`AnyModel`] (packed
//! linear weights, or a validated tree ensemble), evicted
//! least-recently-used. Slots are allocated once at start; a lookup is a scan of at most
//! `capacity` small entries (no hashing, no allocation), which at the capacities a robot uses
//! (tens to a few hundred models) costs well under a microsecond.

use placed_detector::model::AnyModel;

/// One slot: which bank block it holds and when it was last used.
#[derive(Debug)]
struct Slot {
    block: u32,
    last_used: u64,
    model: AnyModel,
}

/// Fixed-capacity LRU of models keyed by bank block index.
#[derive(Debug)]
pub struct ModelLru {
    slots: Vec<Slot>,
    tick: u64,
}

/// No block: a slot that holds nothing yet.
const EMPTY: u32 = u32::MAX;

impl ModelLru {
    /// `capacity` slots, each initialised with a copy of `template` (so every buffer exists).
    pub fn new(capacity: usize, template: &AnyModel) -> ModelLru {
        let slots = (0..capacity.max(1))
            .map(|_| Slot {
                block: EMPTY,
                last_used: 0,
                model: template.clone(),
            })
            .collect();
        ModelLru { slots, tick: 0 }
    }

    /// Slots in all.
    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Slots holding a model.
    pub fn len(&self) -> usize {
        self.slots.iter().filter(|s| s.block != EMPTY).count()
    }

    /// True when nothing is loaded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The slot holding `block`, marking it used.
    pub fn get(&mut self, block: u32) -> Option<usize> {
        let i = self.peek(block)?;
        self.tick += 1;
        self.slots[i].last_used = self.tick;
        Some(i)
    }

    /// The slot holding `block`, without marking it used.
    pub fn peek(&self, block: u32) -> Option<usize> {
        self.slots.iter().position(|s| s.block == block)
    }

    /// Loads `block` into the least recently used slot other than `keep`, with `load` writing
    /// the slot's model in place. On failure the slot is left empty. Returns the slot.
    pub fn insert_with<E>(
        &mut self,
        block: u32,
        keep: Option<usize>,
        load: impl FnOnce(&mut AnyModel) -> Result<(), E>,
    ) -> Result<usize, E> {
        let victim = self
            .slots
            .iter()
            .enumerate()
            .filter(|(i, _)| Some(*i) != keep)
            .min_by_key(|(_, s)| if s.block == EMPTY { 0 } else { s.last_used + 1 })
            .map(|(i, _)| i)
            .unwrap_or(0);
        let s = &mut self.slots[victim];
        s.block = EMPTY;
        load(&mut s.model)?;
        self.tick += 1;
        s.block = block;
        s.last_used = self.tick;
        Ok(victim)
    }

    /// The model in slot `i`.
    pub fn model(&self, i: usize) -> &AnyModel {
        &self.slots[i].model
    }

    /// The block in slot `i` (`None` when empty).
    pub fn block(&self, i: usize) -> Option<u32> {
        let b = self.slots[i].block;
        (b != EMPTY).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use placed_detector::detect::Model;
    use placed_detector::params::ModelGeometry;
    use placed_detector::score::PackedModel;

    fn template() -> AnyModel {
        let g = ModelGeometry::inria();
        AnyModel::Linear(Model {
            packed: PackedModel::pack(
                g.cells_w(),
                g.cells_h(),
                10,
                &vec![0.0; g.cells_w() * g.cells_h() * 10],
                0.0,
            )
            .unwrap(),
            geometry: g,
            lambdas: [0.0, 0.1, 0.1],
            cascade: None,
        })
    }

    #[test]
    fn evicts_least_recently_used_but_never_the_kept_slot() {
        let mut lru = ModelLru::new(3, &template());
        let ok = |_: &mut AnyModel| Ok::<(), ()>(());
        let a = lru.insert_with(10, None, ok).unwrap();
        let b = lru.insert_with(11, None, ok).unwrap();
        let c = lru.insert_with(12, None, ok).unwrap();
        assert_eq!(lru.len(), 3);
        assert_ne!(a, b);
        assert_ne!(b, c);
        lru.get(10);
        // 11 is the least recently used now.
        let d = lru.insert_with(13, None, ok).unwrap();
        assert_eq!(d, b);
        assert!(lru.peek(11).is_none());
        // 12 is now least recent, but kept: 10 goes instead.
        let e = lru.insert_with(14, Some(c), ok).unwrap();
        assert_eq!(e, a);
        assert_eq!(lru.block(c), Some(12));
        // A failed load leaves the slot empty, not half-loaded under the old name.
        let f = lru.insert_with(15, None, |_| Err::<(), _>("corrupt"));
        assert_eq!(f, Err("corrupt"));
        assert!(lru.peek(15).is_none());
        assert_eq!(lru.len(), 2);
    }
}
