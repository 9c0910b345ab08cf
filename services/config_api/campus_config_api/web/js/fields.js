// Plain-language labels and groups of the camera settings (the form is generated from CameraConfig's JSON
// Schema; this adds what a schema cannot say well: words for people, and what is basic or advanced).
// A field missing here still appears, under "Advanced", labelled from its name.

export const SECTIONS = {
  '': 'Camera',
  detector: 'Detection',
  tracker: 'Tracking',
  reid: 'Re-identification across cameras',
  scene: 'Scene events',
};

// path -> [label, basic?, help (optional; default: the schema's description without "(seed: ...)")]
export const FIELDS = {
  name: ['Camera name', true],
  area: ['Campus area', true],
  source: ['Video source', true, 'a file, an rtsp:// URL or a device number'],
  broker_host: ['Edge box address', false, 'the MQTT broker of the camera\'s edge box (for the inventory)'],
  frame_size_px: ['Frame size (width, height, pixels)', true],
  snapshot_allowed: ['Allow privacy-blurred snapshots', true, 'admins may ask for a snapshot with people blurred (for drawing zones)'],
  'detector.model': ['Detection model file', false],
  'detector.input_size_hw': ['Network input size (height, width, pixels)', false, 'multiples of 32; larger finds smaller people, slower'],
  'detector.conf_thres': ['Minimum detection confidence', true, '0 to 1: lower finds more people and more false alarms'],
  'detector.iou_thres': ['Overlap to merge duplicate boxes', false, '0 to 1 (non-maximum suppression)'],
  'detector.classes': ['Object classes to keep (COCO ids)', false, '0 = person; add 24, 26, 28 for bags and suitcases'],
  'detector.cmc_method': ['Camera motion compensation', false],
  'detector.embed_every_s': ['Appearance sample at most every (seconds)', false, 'per part of the picture; 0.7: every 5th frame at 7 fps, every 21st at 30 fps'],
  'detector.embedding_model': ['Appearance model file', false],
  'detector.max_embeddings_per_frame': ['Appearance samples per frame at most', false],
  'detector.embedding_precision': ['Appearance model precision', false, 'fp32, or int8 where the box built it (make models-int8)'],
  'tracker.track_high_thresh': ['Confidence to follow a person', false],
  'tracker.track_low_thresh': ['Lowest confidence still used', false],
  'tracker.new_track_thresh': ['Confidence to start a new person', false],
  'tracker.match_thresh': ['Matching strictness', false],
  'tracker.low_match_thresh': ['Matching strictness, low-confidence boxes', false],
  'tracker.unconfirmed_match_thresh': ['Matching strictness, new people', false],
  'tracker.track_buffer_s': ['Keep a lost person for (seconds)', true, 'how long someone hidden can reappear with the same id'],
  'tracker.aspect_ratio_thresh': ['Widest box shape for a person (width / height)', false],
  'tracker.min_box_frac': ['Smallest person box (fraction of the frame\'s area)', false],
  'tracker.fuse_score': ['Weigh overlaps by confidence', false],
  'tracker.nsa_kalman': ['Smooth less when detections are confident', false, 'confidence-scaled motion filter'],
  'tracker.std_weight_position': ['Motion filter: position noise', false],
  'tracker.std_weight_velocity': ['Motion filter: speed noise', false],
  'tracker.output_box': ['Box reported for a person', false],
  'tracker.duplicate_iou_thresh': ['Overlap at which two tracks are one person', false],
  'tracker.appearance_weight': ['Weight of appearance in matching', false, '0: boxes only'],
  'tracker.appearance_thresh': ['Appearance difference beyond which it does not help', false],
  'tracker.proximity_thresh': ['Distance beyond which appearance does not help', false],
  'tracker.ema_alpha': ['How slowly a person\'s appearance adapts', false],
  'tracker.appearance_veto_thresh': ['Appearance difference that forbids a match', false, '1: off'],
  'reid.retention_s': ['Remember a person who left for (seconds)', true],
  'reid.samples_k': ['Appearance samples per person', false],
  'reid.rule': ['Matching rule', false],
  'reid.mean_threshold': ['Seed rule: mean similarity', false],
  'reid.median_threshold': ['Seed rule: median similarity', false],
  'reid.mode_threshold': ['Seed rule: most common similarity', false],
  'reid.top_k': ['Top-k rule: similarities averaged', false],
  'reid.min_similarity': ['Top-k rule: minimum similarity', false],
  'reid.margin': ['Top-k rule: lead over the runner-up', false],
  'reid.min_travel_s': ['Shortest walk between cameras (seconds)', true],
  'reid.max_travel_s': ['Longest walk between cameras (seconds)', true],
  'reid.max_position_offset_norm': ['Largest offset along the two lines', false],
  'reid.entry_timeout_s': ['Decide about a new arrival after (seconds)', false],
  'scene.unattended_after_s': ['Bag unattended after (seconds)', true, 'how long a bag may stay without its owner before an alert'],
  'scene.carry_min_overlap': ['Bag carried when this much inside a person', false],
  'scene.stitch_s': ['Rejoin a person lost for up to (seconds)', false],
  'scene.stitch_dist_norm': ['Rejoin within this distance (fraction of the frame)', false],
  'scene.speed_time_constant_s': ['Speed smoothing (seconds)', false],
};

export function plainHelp(description) {
  return (description || '').replace(/\s*\(seed:[^)]*\)/g, '').replace(/;\s*the seed's[^;]*/g, '').trim();
}

export function labelOf(path) {
  return FIELDS[path]?.[0] || path.split('.').pop().replace(/_/g, ' ').replace(/^\w/, (c) => c.toUpperCase());
}

export function isBasic(path) {
  return !!FIELDS[path]?.[1];
}

export function helpOf(path, description) {
  return FIELDS[path]?.[2] || plainHelp(description);
}
