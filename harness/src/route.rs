//! The map frame a replayed frame is at: what a localiser would say while a lap of the route
//! is replayed against the bank of its mapping lap.

use placed_client::NO_ID;
use placed_dataset::{Route, RouteFrame};

/// The map frame (a frame of lap `map_lap`) for each frame of the replayed lap: the nearest by
/// pose when the frames have poses, else the frame at the same fraction of the lap; [`NO_ID`]
/// when the map lap has no frames.
pub fn map_frames(route: &Route, frames: &[&RouteFrame], map_lap: u32) -> Vec<u64> {
    let map = route.frames_of_lap(map_lap);
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if let Some(p) = &f.pose
                && let Some((m, _)) = route.nearest_in_lap(map_lap, p)
            {
                return m.frame as u64;
            }
            if map.is_empty() {
                return NO_ID;
            }
            let j = (i * map.len()) / frames.len().max(1);
            map[j.min(map.len() - 1)].frame as u64
        })
        .collect()
}
