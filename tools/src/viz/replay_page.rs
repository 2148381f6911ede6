//! The HTML replay: one self-contained page that plays an episode.
//!
//! The page is `replay.html` with the episode log put in a JSON script
//! element; its script and style are inline, so the file works offline and
//! from `file://`. When it has drawn, the page sets
//! `data-replay-status="ok"`, `data-replay-frames` and `data-replay-colours`
//! on its `<html>` element; on a script error the status reads
//! `error: MESSAGE`. Headless browser tests read those.

use super::episode_log::EpisodeLog;

/// The page, with [`PLACEHOLDER`] where the episode goes.
const TEMPLATE: &str = include_str!("replay.html");

/// The marker in the template that the episode's JSON replaces.
const PLACEHOLDER: &str = "/*EPISODE_JSON*/";

/// JSON that is safe inside a `<script>` element: no `<` at all, so neither
/// `</script>` nor `<!--` can end or change it. Outside strings JSON has no
/// `<`; inside them `\u003c` means the same character.
fn script_safe(json: &str) -> String {
    json.replace('<', "\\u003c")
}

/// The replay page for `log`.
pub fn html(log: &EpisodeLog) -> String {
    TEMPLATE.replacen(PLACEHOLDER, &script_safe(&log.to_json()), 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::policy::Greedy;
    use world::Scenario;

    #[test]
    fn the_template_has_one_placeholder() {
        assert_eq!(TEMPLATE.matches(PLACEHOLDER).count(), 1);
    }

    #[test]
    fn the_page_is_self_contained() {
        let log = EpisodeLog::record(&Scenario::load("paper-n3").unwrap(), &mut Greedy::new(), 0);
        let page = html(&log);
        assert!(!page.contains(PLACEHOLDER));
        for remote in ["http://", "https://", "src=", "<link", "@import"] {
            assert!(
                !page.contains(remote),
                "the page refers to something outside it: `{remote}`"
            );
        }
        // The embedded episode reads back as the same log.
        let start =
            page.find(r#"type="application/json">"#).unwrap() + r#"type="application/json">"#.len();
        let end = start + page[start..].find("</script>").unwrap();
        assert!(
            EpisodeLog::from_json(&page[start..end]).unwrap() == log,
            "the embedded log differs"
        );
    }

    #[test]
    fn names_cannot_break_out_of_the_script() {
        let mut log =
            EpisodeLog::record(&Scenario::load("paper-n3").unwrap(), &mut Greedy::new(), 0);
        log.policy = "</script><script>alert(1)</script><!--".to_string();
        let page = html(&log);
        assert_eq!(
            page.matches("</script>").count(),
            TEMPLATE.matches("</script>").count()
        );
        let start =
            page.find(r#"type="application/json">"#).unwrap() + r#"type="application/json">"#.len();
        let end = start + page[start..].find("</script>").unwrap();
        assert_eq!(
            EpisodeLog::from_json(&page[start..end]).unwrap().policy,
            log.policy
        );
    }
}
