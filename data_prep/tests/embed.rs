//! A dataset's embedding cache: every distinct "a person [action word]" and the empty prompt,
//! encoded once.

use data_prep::embed::{embed_dataset, encoder};
use text::EmbeddingCache;

mod common;

#[test]
fn the_dataset_cache_holds_each_text_once() {
    let dir = common::prepared(38, 1);
    let enc = encoder(None).unwrap();
    let first = embed_dataset(enc.as_ref(), dir.path(), "all", false).unwrap();
    // 15 action words → 15 simplified texts, plus ""
    assert_eq!((first.texts, first.encoded, first.dim), (16, 16, 384));
    let again = embed_dataset(enc.as_ref(), dir.path(), "all", true).unwrap();
    assert_eq!(again.encoded, again.texts - 16, "only the captions are new");
    let cache = EmbeddingCache::open(&first.cache, enc.as_ref()).unwrap();
    let kicks = cache.get("a person kicks").unwrap();
    let direct = enc.encode(&["a person kicks"]).unwrap();
    let d = kicks
        .iter()
        .zip(direct.row(0))
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(d < 1e-5, "{d}");
    assert!(
        cache.get("").is_some(),
        "the empty prompt for classifier-free guidance"
    );
}
