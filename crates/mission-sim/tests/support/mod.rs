//! What several integration tests build the same way: a square rough-terrain site and the
//! fixture boulders.

use mission_sim::site::{Site, SiteParams, TerrainParams};
use mission_sim::stones::{ManifestEntry, Stone, fixtures_dir, load_set};

/// A site of `size` × `size` m of the default rough terrain made with `seed`, no stones.
pub fn terrain_site(size: f64, seed: u64) -> Site {
    Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: size,
            size_y: size,
            seed,
            ..Default::default()
        },
        ..Default::default()
    })
    .unwrap()
}

/// The fixture boulders (`fixtures/stones/boulders`) in manifest order.
pub fn boulders() -> Vec<(ManifestEntry, Stone)> {
    load_set(&fixtures_dir().join("boulders")).unwrap()
}
