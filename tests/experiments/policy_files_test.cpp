// Every ppo and ppo-clip run writes policy.bin; `rkhs eval` on it prints the JSON contract
// (mean_return, std_return, episodes, env, backend) and, with the run's seed and episode count,
// the run's own final evaluation exactly (the same episodes, the same policy, bit for bit).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/process.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "testing/errors.hpp"
#include "testing/run_rkhs.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace policy_files_test {
namespace fs = std::filesystem;
using rkhs::testing::RunRkhs;

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// `rkhs run` of `config` into dir/results; returns the run folder.
fs::path RunConfig(const rkhs::testing::TempDir& dir, const std::string& config,
                   const std::string& experiment) {
  const std::string path = dir.File("c.toml");
  std::ofstream(path) << config;
  const auto r =
      RunRkhs("run " + path + " --no-progress --threads 1 --results " + dir.File("results"));
  EXPECT_EQ(r.code, 0) << r.output;
  for (const auto& e : fs::directory_iterator(dir.path() / "results" / experiment))
    if (e.is_directory() && e.path().filename().string()[0] != '.') return e.path();
  ADD_FAILURE() << "no run folder";
  return {};
}

// A 512-step PPO-clip run (8 iterations of 64 steps) on `env`, evaluated on 2 episodes every
// `eval_every` iterations; returns the run folder.
fs::path TinyPpoClipRun(const rkhs::testing::TempDir& dir, const std::string& name, int seed,
                        const std::string& env, int eval_every) {
  return RunConfig(dir,
                   "[experiment]\nkind = \"ppo-clip\"\nname = \"" + name +
                       "\"\nseed = " + std::to_string(seed) + "\n[env]\nname = \"" + env +
                       "\"\n[ppo_clip]\ntotal_timesteps = 512\nnum_steps = 64\neval_every = " +
                       std::to_string(eval_every) + "\neval_episodes = 2\n",
                   name);
}

// The last non-empty line of a program's output, as JSON (what `rkhs eval` and `rkhs irl demos`
// print).
nlohmann::json LastJsonLine(const std::string& output) {
  std::string last;
  std::istringstream lines(output);
  for (std::string line; std::getline(lines, line);)
    if (!line.empty()) last = line;
  return nlohmann::json::parse(last);
}

nlohmann::json EvalJson(const std::string& args) {
  const auto r = RunRkhs("eval " + args);
  EXPECT_EQ(r.code, 0) << r.output;
  return LastJsonLine(r.output);
}

void ExpectContract(const nlohmann::json& j, int episodes, const std::string& env,
                    const std::string& backend) {
  for (const char* key : {"mean_return", "std_return", "episodes", "env", "backend"})
    EXPECT_TRUE(j.contains(key)) << key << " missing in " << j.dump();
  EXPECT_EQ(j["episodes"], episodes);
  EXPECT_EQ(j["env"], env);
  EXPECT_EQ(j["backend"], backend);
  EXPECT_GE(j["std_return"].get<double>(), 0.0);
}

TEST(PolicyFiles, PpoRunWritesPolicyAndEvalReproducesItsFinalEvaluation) {
  for (const char* representation : {"exact", "landmark"}) {
    rkhs::testing::TempDir dir(std::string("policy_run_") + representation);
    const std::string standardize =
        std::string(representation) == "landmark" ? "first-batch" : "per-batch";
    const fs::path run = RunConfig(dir, std::string(R"(
[experiment]
name = "tiny"
seed = 4
[env]
name = "cartpole"
backend = "box2d"
[samples]
initial = 150
[training]
max_iterations = 3
standardize = ")") + standardize + R"("
[policy]
representation = ")" + representation + R"("
[eval]
every = 3
episodes = 3
)",
                                   "tiny");
    ASSERT_TRUE(fs::is_regular_file(run / kPolicyFileName)) << representation;
    const nlohmann::json summary = ReadJson(run / "summary.json");
    const double in_run = summary["final_eval_return"].get<double>();
    // The recorded environment (Box2D CartPole), the run's seed and episode count.
    const nlohmann::json j =
        EvalJson("--policy " + (run / kPolicyFileName).string() + " --episodes 3 --seed 4");
    ExpectContract(j, 3, "cartpole", "box2d");
    EXPECT_EQ(j["mean_return"].get<double>(), in_run) << representation;
    // In process, the same.
    PolicyEvaluation e;
    e.policy = (run / kPolicyFileName).string();
    e.episodes = 3;
    e.seed = 4;
    EXPECT_EQ(EvaluatePolicyFile(e)["mean_return"].get<double>(), in_run);
    // The header records the run: its resolved config (config.toml) and environment.
    const rl::PolicyFile file = rl::LoadPolicyFile(e.policy);
    std::ifstream config(run / "config.toml");
    std::stringstream text;
    text << config.rdbuf();
    EXPECT_EQ(file.provenance.config, text.str());
    EXPECT_EQ(file.provenance.env_backend, "box2d");
    EXPECT_EQ(file.kind, "rkhs-softmax");
    // Another environment by name (the analytic twin), greedy.
    const nlohmann::json g = EvalJson("--policy " + e.policy +
                                      " --episodes 2 --greedy --env cartpole --backend analytic");
    ExpectContract(g, 2, "cartpole", "analytic");
    // The recorded environment on its other backend: the Box2D-only parameters are dropped.
    ExpectContract(EvalJson("--policy " + e.policy + " --episodes 2 --backend analytic"), 2,
                   "cartpole", "analytic");
    const auto bad = RunRkhs("eval --policy " + e.policy + " --episodes 2 --backend mujoco");
    EXPECT_EQ(bad.code, 2);
    EXPECT_EQ(bad.output.rfind("rkhs: error: --backend: ", 0), 0u) << bad.output;
  }
}

TEST(PolicyFiles, PpoClipRunWritesPolicyAndEvalReproducesItsFinalEvaluation) {
  rkhs::testing::TempDir dir("policy_run_ppo_clip");
  const fs::path run = TinyPpoClipRun(dir, "tinyclip", 2, "acrobot", 2);
  ASSERT_TRUE(fs::is_regular_file(run / kPolicyFileName));
  const double in_run = ReadJson(run / "summary.json")["final_eval_return"].get<double>();
  const nlohmann::json j =
      EvalJson("--policy " + (run / kPolicyFileName).string() + " --episodes 2 --seed 2");
  ExpectContract(j, 2, "acrobot", "analytic");
  EXPECT_EQ(j["mean_return"].get<double>(), in_run);
  EXPECT_EQ(rl::LoadPolicyFile((run / kPolicyFileName).string()).kind, "ppo-clip-mlp");
}

// policy.initial: a ppo config warm-starts from a landmark run's policy.bin. The resolved
// config.toml records the path and the file's FNV-1a 64; the first evaluation of a warm start
// whose only step cannot move the policy (Delta = 1e-300, the dictionary full) is `rkhs eval` of
// the initial file with the same seed and episodes, bit for bit; a missing file, a PPO-clip
// file and a changed file are refused naming the key.
TEST(PolicyFiles, PolicyInitialWarmStartsARunAndIsRecordedInItsConfig) {
  rkhs::testing::TempDir dir("policy_initial");
  // A landmark config: its name, iterations, and the extra lines of [policy], [schedule] and
  // [landmarks].
  auto config = [](const std::string& name, int iterations, const std::string& policy,
                   const std::string& schedule, const std::string& landmarks) {
    return "[experiment]\nname = \"" + name + "\"\nseed = 4\n[env]\nname = \"cartpole\"\n" +
           "[samples]\ninitial = 150\n[training]\nmax_iterations = " + std::to_string(iterations) +
           "\nstandardize = \"first-batch\"\n" +
           "[eval]\nevery = 1\nepisodes = 4\n[policy]\nrepresentation = \"landmark\"\n" + policy +
           "[schedule]\nrule = \"power\"\n" + schedule + "[landmarks]\nald_threshold = 0.05\n" +
           landmarks;
  };
  const fs::path first = RunConfig(dir, config("first", 3, "", "", ""), "first");
  const std::string file = (first / kPolicyFileName).string();
  const Eigen::Index atoms = rl::LoadPolicyFile(file).Array("block0.centers").rows();
  ASSERT_GT(atoms, 10);
  const fs::path warm = RunConfig(dir,
                                  config("warm", 1, "initial = \"" + file + "\"\n", "c = 1e-300\n",
                                         "max_size = " + std::to_string(atoms) + "\n"),
                                  "warm");
  std::ifstream config_in(warm / "config.toml");
  std::stringstream resolved;
  resolved << config_in.rdbuf();
  std::ifstream bytes_in(file, std::ios::binary);
  std::stringstream bytes;
  bytes << bytes_in.rdbuf();
  const std::string hash = rl::Fnv1a64Hex(bytes.str());
  EXPECT_NE(resolved.str().find(file), std::string::npos) << resolved.str();
  EXPECT_NE(resolved.str().find("initial_hash = "), std::string::npos) << resolved.str();
  EXPECT_NE(resolved.str().find(hash), std::string::npos) << resolved.str();
  const double warm_eval = ReadJson(warm / "summary.json")["final_eval_return"].get<double>();
  const nlohmann::json e = EvalJson("--policy " + file + " --episodes 4 --seed 4");
  EXPECT_EQ(e["mean_return"].get<double>(), warm_eval);

  // Refusals, before any run starts, naming the key.
  auto refusal = [&](const std::string& initial, const std::string& extra,
                     const std::string& landmarks = "") {
    const std::string path = dir.File("bad.toml");
    std::ofstream(path) << config("bad", 1, "initial = \"" + initial + "\"\n" + extra, "",
                                  landmarks);
    const auto r =
        RunRkhs("run " + path + " --no-progress --threads 1 --results " + dir.File("results"));
    EXPECT_NE(r.code, 0);
    return r.output;
  };
  const std::string missing = refusal(dir.File("none.bin"), "");
  EXPECT_NE(
      missing.find("config key 'policy.initial' = '" + dir.File("none.bin") + "': no such file"),
      std::string::npos)
      << missing;
  const fs::path clip = TinyPpoClipRun(dir, "clip", 1, "cartpole", 0);
  const std::string clip_out = refusal((clip / kPolicyFileName).string(), "");
  EXPECT_NE(clip_out.find("policy.initial = '" + (clip / kPolicyFileName).string() +
                          "': a policy file of kind 'ppo-clip-mlp', not an RKHS-PPO policy"),
            std::string::npos)
      << clip_out;
  const std::string small = refusal(file, "", "max_size = 3\n");
  EXPECT_NE(small.find("config key 'policy.initial' = '" + file + "': " + std::to_string(atoms) +
                       " atoms, more than landmarks.max_size = 3"),
            std::string::npos)
      << small;
  // Refused before any run: no run folder (the experiment folder may hold the runner's files).
  if (fs::exists(dir.path() / "results" / "bad")) {
    for (const auto& entry : fs::directory_iterator(dir.path() / "results" / "bad"))
      EXPECT_EQ(entry.path().filename().string()[0], '.') << entry.path();
  }
  const std::string changed = refusal(file, "initial_hash = \"0123456789abcdef\"\n");
  EXPECT_NE(changed.find("policy.initial_hash = \"0123456789abcdef\" (the file changed)"),
            std::string::npos)
      << changed;
}

// irl-continuous nests the ppo keys; its policy starts uniform, so policy.initial is refused.
TEST(PolicyFiles, IrlContinuousRefusesPolicyInitial) {
  const toml::table config = toml::parse(
      "[experiment]\nkind = \"irl-continuous\"\nname = \"x\"\n[env]\nname = \"cartpole\"\n"
      "[training]\nstandardize = \"first-batch\"\n[policy]\nrepresentation = \"landmark\"\n"
      "initial = \"p.bin\"\n");
  std::string message;
  try {
    FindExperimentKind("irl-continuous").driver.resolve(config);
  } catch (const Error& e) {
    message = e.what();
  }
  EXPECT_EQ(message,
            "config key 'policy.initial' = 'p.bin': not read by kind irl-continuous (its policy "
            "starts uniform)");
}

// `rkhs irl demos --expert FILE` records the file's policy (no training): the episodes' mean
// return equals the demo CSV's rewards summed per episode and an in-process RecordEpisodes of the
// loaded policy with the same seed; the JSON names the source file; --config with --expert, or
// neither, is refused in one line.
TEST(PolicyFiles, DemosFromAnExpertFileRecordThatPolicy) {
  rkhs::testing::TempDir dir("policy_demos");
  const fs::path run = TinyPpoClipRun(dir, "expert", 3, "cartpole", 0);
  const std::string file = (run / kPolicyFileName).string();
  const std::string csv = dir.File("demos/d.csv");
  const auto r = RunRkhs("irl demos --expert " + file + " --episodes 4 --seed 9 --output " + csv);
  ASSERT_EQ(r.code, 0) << r.output;
  const nlohmann::json j = LastJsonLine(r.output);
  EXPECT_EQ(j["expert_policy"], file);
  EXPECT_EQ(j["expert_policy_kind"], "ppo-clip-mlp");
  EXPECT_EQ(j["env"], "cartpole");
  EXPECT_EQ(j["backend"], "analytic");
  EXPECT_EQ(j["episodes"], 4);
  EXPECT_FALSE(j.contains("config"));
  const OpenedPolicy o = OpenPolicyFile(file, "", "");
  const irl::Demonstrations d = irl::RecordEpisodes(*o.policy, *o.env, 4, 9);
  EXPECT_EQ(j["expert_return"].get<double>(), d.MeanReturn());
  const base::Transitions t = base::ReadTransitionsCsv(csv);
  EXPECT_EQ(t.size(), d.data.size());
  EXPECT_EQ(j["transitions"].get<std::int64_t>(), d.data.size());
  EXPECT_NEAR(t.rewards.sum() / 4.0, d.MeanReturn(), 1e-12);
  // The header line names the source.
  std::ifstream in(csv);
  std::string head;
  std::getline(in, head);
  EXPECT_NE(head.find("the ppo-clip-mlp policy " + file), std::string::npos) << head;
  auto bad = RunRkhs("irl demos --episodes 2 --output " + dir.File("x.csv"));
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.output.find("give exactly one of --config"), std::string::npos) << bad.output;
  bad = RunRkhs("irl demos --expert " + file + " --config c.toml --output " + dir.File("x.csv"));
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.output.find("give exactly one of --config"), std::string::npos) << bad.output;
  bad = RunRkhs("irl demos --expert " + file + " --env acrobot --output " + dir.File("y/x.csv"));
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.output.find("observations of size 6 and 3 actions"), std::string::npos)
      << bad.output;
  EXPECT_FALSE(fs::exists(dir.File("x.csv")));
  EXPECT_FALSE(fs::exists(dir.File("y")));  // nothing made for a refused expert
}

TEST(PolicyFiles, EvalRefusesBadFilesAndMismatchedEnvironments) {
  rkhs::testing::TempDir dir("policy_eval_bad");
  const std::string bad = dir.File("bad.bin");
  std::ofstream(bad) << "not a policy";
  auto r = RunRkhs("eval --policy " + bad + " --episodes 2");
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.output, "rkhs: error: policy file '" + bad +
                          "': not a policy file (no 'RKHSPOL' magic at its start)\n");
  // A policy without a recorded environment needs --env; a CartPole policy does not fit Acrobot.
  const std::string p = dir.File("p.bin");
  rl::PolicyFile f;
  f.kind = "ppo-clip-mlp";
  f.num_actions = 2;
  f.obs_dim = 4;
  f.policy_json = R"({"sizes": [4, 2], "activation": "tanh"})";
  f.arrays.push_back({"params", Eigen::MatrixXd::Zero(10, 1)});
  rl::SavePolicyFile(p, f);
  r = RunRkhs("eval --policy " + p + " --episodes 2");
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.output, "rkhs: error: policy file '" + p + "': records no environment; give --env\n");
  r = RunRkhs("eval --policy " + p + " --episodes 2 --env acrobot");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("observations of size 6 and 3 actions, the policy's 4 and 2"),
            std::string::npos)
      << r.output;
  r = RunRkhs("eval --policy " + p + " --episodes 0 --env cartpole");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--episodes = 0"), std::string::npos) << r.output;
  // The uniform policy (zero weights) on CartPole: sampled returns, one JSON line.
  ExpectContract(EvalJson("--policy " + p + " --episodes 2 --env cartpole"), 2, "cartpole",
                 "analytic");
}

// The file of `path` as bytes ("" when missing).
std::string Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Files of `dir` whose names start with `prefix` (temporary files left behind).
int FilesStartingWith(const fs::path& dir, const std::string& prefix) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir))
    n += e.path().filename().string().rfind(prefix, 0) == 0 ? 1 : 0;
  return n;
}

// --video: a .gif from the toolkit's encoder; a .mp4 is that GIF converted by ffmpeg
// ($RKHS_FFMPEG). A stand-in ffmpeg (a shell script that records its arguments and "encodes" by
// copying its -i input to its output) checks what is handed over — the same episode's GIF, the
// H.264-compatible options — and that a failing or missing ffmpeg leaves nothing behind; with a
// real ffmpeg and ffprobe installed, the MP4 decodes to the GIF's frame count.
TEST(PolicyFiles, VideoWritesAGifOrThroughFfmpegAnMp4) {
  rkhs::testing::TempDir dir("policy_video");
  const fs::path run = TinyPpoClipRun(dir, "clip", 1, "cartpole", 4);
  PolicyEvaluation e;
  e.policy = (run / kPolicyFileName).string();
  e.episodes = 1;
  e.video_max_frames = 12;
  e.video = dir.File("a.gif");
  const nlohmann::ordered_json gif_out = EvaluatePolicyFile(e);
  const std::string gif = Bytes(dir.path() / "a.gif");
  ASSERT_EQ(gif.rfind("GIF89a", 0), 0u);
  const int frames = gif_out["video_frames"].get<int>();
  EXPECT_GE(frames, 2);
  EXPECT_LE(frames, 12);

  const std::string fake = dir.File("fake_ffmpeg.sh");
  std::ofstream(fake) << "#!/bin/sh\n"
                         "echo \"$@\" >> \"$(dirname \"$0\")/args.txt\"\n"
                         "[ \"$2\" = \"-version\" ] && exit 0\n"
                         "in=; prev=; for a in \"$@\"; do [ \"$prev\" = -i ] && in=$a; prev=$a; "
                         "done\n"
                         "[ -n \"$FAKE_FFMPEG_FAIL\" ] && { printf partial > \"$prev\"; exit 3; }\n"
                         "cp \"$in\" \"$prev\"\n";
  fs::permissions(fake, fs::perms::owner_all);
  ASSERT_EQ(setenv("RKHS_FFMPEG", fake.c_str(), 1), 0);
  e.video = dir.File("b.mp4");
  const nlohmann::ordered_json mp4_out = EvaluatePolicyFile(e);
  EXPECT_EQ(Bytes(dir.path() / "b.mp4"), gif);  // the stand-in copies the GIF it was given
  EXPECT_EQ(mp4_out["video_frames"].get<int>(), frames);
  const std::string args = Bytes(dir.path() / "args.txt");
  EXPECT_NE(args.find("-pix_fmt yuv420p"), std::string::npos) << args;
  EXPECT_NE(args.find("-f mp4"), std::string::npos) << args;
  EXPECT_EQ(FilesStartingWith(dir.path(), ".b.mp4.tmp"), 0);

  // ffmpeg fails after writing part of its output: an error, no b2.mp4, no temporary file.
  ASSERT_EQ(setenv("FAKE_FFMPEG_FAIL", "1", 1), 0);
  e.video = dir.File("b2.mp4");
  std::string message = rkhs::testing::ErrorOf([&] { EvaluatePolicyFile(e); });
  unsetenv("FAKE_FFMPEG_FAIL");
  EXPECT_NE(message.find("failed (exit status 3); nothing written"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(dir.path() / "b2.mp4"));
  EXPECT_EQ(FilesStartingWith(dir.path(), ".b2.mp4.tmp"), 0);

  // No ffmpeg: refused before the evaluation, naming what to install; another extension too.
  ASSERT_EQ(setenv("RKHS_FFMPEG", dir.File("no-such-ffmpeg").c_str(), 1), 0);
  message = rkhs::testing::ErrorOf([&] { EvaluatePolicyFile(e); });
  EXPECT_NE(message.find("does not run (Debian: apt-get install ffmpeg"), std::string::npos)
      << message;
  unsetenv("RKHS_FFMPEG");
  e.video = dir.File("c.avi");
  message = rkhs::testing::ErrorOf([&] { EvaluatePolicyFile(e); });
  EXPECT_NE(message.find("not '.avi'"), std::string::npos) << message;

  // A real ffmpeg: the MP4 decodes to the GIF's frames.
  if (base::RunProgram({"ffmpeg", "-version"}, base::ChildOutput::kDiscard) != 0 ||
      base::RunProgram({"ffprobe", "-version"}, base::ChildOutput::kDiscard) != 0) {
    std::cout << "[ note ] no ffmpeg/ffprobe installed: the real MP4 encode was not checked\n";
    return;
  }
  e.video = dir.File("real.mp4");
  EvaluatePolicyFile(e);
  const std::optional<std::string> probed = base::ProgramOutput(
      {"ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
       "stream=nb_read_frames,codec_name,pix_fmt", "-of", "csv=p=0", e.video});
  ASSERT_TRUE(probed.has_value());
  EXPECT_EQ(*probed, "h264,yuv420p," + std::to_string(frames) + "\n");
}

}  // namespace policy_files_test
}  // namespace rkhs::experiments
