// The runs' policy files and `rkhs eval` (rkhs/experiments/policy_files.hpp).
#include "rkhs/experiments/policy_files.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/process.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/envs/render.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments {

rl::PolicyProvenance RunProvenance(const std::string& env_name, const envs::EnvOptions& env,
                                   const std::string& resolved_config) {
  rl::PolicyProvenance p;
  p.env_name = env_name;
  p.env_backend = env.backend;
  p.env_max_episode_steps = env.max_episode_steps;
  p.env_parameters = envs::ParameterValues(env_name, env);
  p.config = resolved_config;
  p.git_commit = GitCommit();
  return p;
}

namespace {

// --video's container: ".gif" (the toolkit's own encoder) or ".mp4" (that GIF converted by
// ffmpeg, when it is installed).
enum class VideoFormat { kNone, kGif, kMp4 };

VideoFormat VideoFormatOf(const std::string& video) {
  if (video.empty()) return VideoFormat::kNone;
  const std::string ext = std::filesystem::path(video).extension().string();
  if (ext == ".gif") return VideoFormat::kGif;
  if (ext == ".mp4") return VideoFormat::kMp4;
  throw Error("--video '" + video +
              "': writes an animated GIF (.gif) or, through ffmpeg, an MP4 "
              "(.mp4); not '" +
              ext + "'");
}

// The ffmpeg program: $RKHS_FFMPEG (a program name or path, not a command line), else ffmpeg.
std::string FfmpegProgram() {
  const char* env = std::getenv("RKHS_FFMPEG");
  return env != nullptr && *env != '\0' ? env : "ffmpeg";
}

// Refuses .mp4 before the evaluation runs when ffmpeg cannot be started.
void CheckFfmpeg(const std::string& video) {
  const std::string ffmpeg = FfmpegProgram();
  if (base::RunProgram({ffmpeg, "-hide_banner", "-version"}, base::ChildOutput::kDiscard) != 0)
    throw Error("--video '" + video + "': an MP4 is encoded by ffmpeg, and '" + ffmpeg +
                "' does not run (Debian: apt-get install ffmpeg; $RKHS_FFMPEG names another "
                "program); write a .gif instead");
}

// The GIF converted by ffmpeg into `video` (-nostdin: it must not read the caller's terminal or
// pipe): H.264 in yuv420p (what browsers and players read;
// its chroma subsampling needs even sides, hence the scale to even ones), the GIF's frame rate.
// ffmpeg writes a temporary file beside `video` that is renamed over it only after ffmpeg
// succeeded; the temporary GIF and a partial MP4 are removed in every case.
void WriteMp4(const std::string& video, const std::string& gif_bytes) {
  const std::filesystem::path target(video);
  const std::string stem = (target.parent_path() / ("." + target.filename().string())).string() +
                           ".tmp-" + std::to_string(::getpid());
  const std::string gif = stem + ".gif", mp4 = stem + ".mp4";
  struct Cleanup {
    std::vector<std::string> paths;
    ~Cleanup() {
      for (const std::string& p : paths) {
        std::error_code ec;
        std::filesystem::remove(p, ec);
      }
    }
  } cleanup{{gif, mp4}};
  base::WriteTextAtomically(gif, gif_bytes, "--video");
  const int status =
      base::RunProgram({FfmpegProgram(), "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
                        "-i", gif, "-vf", "scale=trunc(iw/2)*2:trunc(ih/2)*2", "-pix_fmt",
                        "yuv420p", "-movflags", "+faststart", "-f", "mp4", mp4});
  if (status != 0 || !std::filesystem::is_regular_file(mp4))
    throw Error("--video '" + video + "': " + FfmpegProgram() + " failed (exit status " +
                std::to_string(status) + "); nothing written");
  std::error_code ec;
  std::filesystem::rename(mp4, target, ec);
  if (ec) throw Error("--video '" + video + "': cannot rename the encoded file: " + ec.message());
}

// The policy class the file's kind names.
std::unique_ptr<rl::StochasticPolicy> PolicyOf(const rl::PolicyFile& file,
                                               const std::string& path) {
  try {
    if (file.kind == "rkhs-softmax")
      return std::make_unique<policy::SoftmaxPolicy>(policy::SoftmaxPolicy::FromPolicyFile(file));
    if (file.kind == "ppo-clip-mlp")
      return std::make_unique<search::MlpPolicy>(search::MlpPolicy::FromPolicyFile(file));
  } catch (const Error& e) {
    throw Error(rl::NamingPolicyFile(path, e.what()));
  }
  throw Error(rl::NamingPolicyFile(path, "policy file: kind = '" + Excerpt(file.kind) +
                                             "': unknown (known: rkhs-softmax, ppo-clip-mlp)"));
}

}  // namespace

OpenedPolicy OpenPolicyFile(const std::string& path, const std::string& env,
                            const std::string& backend) {
  OpenedPolicy o;
  o.file = rl::LoadPolicyFile(path);
  o.policy = PolicyOf(o.file, path);
  o.env_name = env;
  envs::EnvOptions& options = o.env_options;
  if (o.env_name.empty()) {
    const rl::PolicyProvenance& p = o.file.provenance;
    if (p.env_name.empty())
      throw Error(rl::NamingPolicyFile(path, "policy file: records no environment; give --env"));
    o.env_name = p.env_name;
    options.backend = p.env_backend;
    options.max_episode_steps = p.env_max_episode_steps;
    for (const auto& [key, text] : p.env_parameters) options.parameters[key] = text;
    if (!backend.empty()) {
      // Another backend of the recorded environment: the parameters it does not read go.
      options.backend = backend;
      try {
        for (const std::string& key : envs::FindBackend(o.env_name, backend).ignored_keys)
          options.parameters.erase(key);
      } catch (const Error& err) {
        throw Error(std::string("--backend: ") + err.what());
      }
    }
  } else if (!backend.empty()) {
    options.backend = backend;
  }
  try {
    o.env = envs::MakeEnvironment(o.env_name, options);
  } catch (const Error& err) {
    throw Error(std::string(env.empty() ? "the recorded environment: " : "--env: ") + err.what());
  }
  const rl::EnvSpec& spec = o.env->spec();
  if (spec.obs_dim != o.file.obs_dim || spec.num_actions != o.file.num_actions)
    throw Error("--env " + o.env_name + " (" + options.backend + "): observations of size " +
                std::to_string(spec.obs_dim) + " and " + std::to_string(spec.num_actions) +
                " actions, the policy's " + std::to_string(o.file.obs_dim) + " and " +
                std::to_string(o.file.num_actions));
  return o;
}

nlohmann::ordered_json EvaluatePolicyFile(const PolicyEvaluation& e) {
  const VideoFormat video = VideoFormatOf(e.video);
  if (video == VideoFormat::kMp4) CheckFfmpeg(e.video);
  if (e.episodes < 1 || e.episodes > 10'000'000)
    throw Error(FieldValue("--episodes", e.episodes) + ": must be in [1, 10000000]");
  const OpenedPolicy o = OpenPolicyFile(e.policy, e.env, e.backend);
  rl::EvaluationOptions eo;
  eo.episodes = e.episodes;
  eo.seed = e.seed;
  eo.greedy = e.greedy;
  eo.max_episode_steps = e.max_episode_steps;
  const rl::EvaluationResult r = rl::MonteCarloEvaluate(*o.policy, *o.env, eo);
  double var = 0.0;
  for (const double x : r.returns) var += (x - r.mean_return) * (x - r.mean_return);
  var /= static_cast<double>(r.returns.size());
  nlohmann::ordered_json out = nlohmann::ordered_json::object();
  out["mean_return"] = r.mean_return;
  out["std_return"] = std::sqrt(var);
  out["episodes"] = e.episodes;
  out["env"] = o.env_name;
  out["backend"] = o.env_options.backend;
  if (!e.video.empty()) {
    const std::vector<base::Image> frames = EpisodeFrames(o, e);
    const int fps = envs::RenderFps(o.env_name);
    std::string gif =
        base::EncodeGif(frames, envs::RenderPalette(), static_cast<int>(std::lround(100.0 / fps)));
    if (video == VideoFormat::kMp4)
      WriteMp4(e.video, gif);
    else
      base::WriteTextAtomically(e.video, gif, "--video");
    out["video"] = e.video;
    out["video_frames"] = frames.size();
  }
  return out;
}

std::vector<base::Image> EpisodeFrames(const OpenedPolicy& o, const PolicyEvaluation& e) {
  if (!envs::CanRender(o.env_name))
    throw Error("--video: environment '" + o.env_name +
                "' has no pictures (rendering: cartpole, acrobot)");
  if (e.video_max_frames < 1)
    throw Error(FieldValue("--video-frames", e.video_max_frames) + ": must be >= 1");
  // Evaluation episode 0 exactly as rl::MonteCarloEvaluate runs it.
  auto env = o.env->Clone();
  const bool has_limit = env->spec().max_episode_steps > 0;
  Eigen::VectorXd obs = env->Reset(base::StreamSeed(e.seed, base::Stream::kEvalEpisodes, 0));
  std::mt19937_64 rng(base::StreamSeed(e.seed, base::Stream::kEvalPolicy, 0));
  Eigen::VectorXd next(env->spec().obs_dim), probs(env->spec().num_actions);
  std::vector<base::Image> frames{envs::RenderFrame(o.env_name, o.env_options, env->state())};
  for (int t = 1; static_cast<int>(frames.size()) < e.video_max_frames; ++t) {
    int a;
    if (e.greedy) {
      a = o.policy->GreedyAction(obs);
    } else {
      o.policy->ProbabilitiesAt(obs, probs);
      a = base::SampleIndex(probs, rng);
    }
    const rl::StepOutcome out = env->StepInto(a, next);
    frames.push_back(envs::RenderFrame(o.env_name, o.env_options, env->state()));
    if (out.terminated || out.truncated || (!has_limit && t >= e.max_episode_steps)) break;
    obs.swap(next);
  }
  return frames;
}

void WriteRunCheckpoint(const std::filesystem::path& run_dir, const std::string& config,
                        const std::string& state) {
  base::StateArchive ar = base::StateArchive::ForSaving();
  std::string format = "rkhs-checkpoint", cfg = config;
  int version = 1;
  ar.Field("format", format);
  ar.Field("format_version", version);
  ar.Field("config", cfg);
  // A saving archive only reads its fields: the state (hundreds of MB for a large landmark
  // replay) is appended without a copy.
  ar.Field("state", const_cast<std::string&>(state));
  base::WriteTextAtomically((run_dir / kCheckpointFileName).string(), ar.bytes(), "checkpoint");
}

std::optional<std::string> ReadRunCheckpoint(const std::filesystem::path& run_dir,
                                             const std::string& config) {
  const std::filesystem::path path = run_dir / kCheckpointFileName;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::nullopt;
  const std::string source = "checkpoint '" + path.string() + "'";
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(source + ": cannot be read");
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  base::StateArchive ar = base::StateArchive::ForLoading(bytes, source);
  std::string format, cfg, state;
  int version = 0;
  ar.Field("format", format);
  if (format != "rkhs-checkpoint") throw Error(source + ": format = '" + Excerpt(format) + "'");
  ar.Field("format_version", version);
  if (version != 1)
    throw Error(source + ": format_version = " + std::to_string(version) +
                ", this build reads version 1");
  ar.Field("config", cfg);
  if (cfg != config)
    throw Error(source + ": written for another config (its config.toml differs from the run's)");
  ar.Field("state", state);
  ar.ExpectEnd();
  return state;
}

}  // namespace rkhs::experiments
