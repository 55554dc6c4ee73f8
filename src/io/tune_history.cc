// The tuning history, STEM_history.csv: what `tune --resume` replays. Its first line holds the
// fingerprints of what decides a cost, each row ends in a check of its own cells.
#include <iterator>
#include <limits>

#include "bstune/format.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/tune_io.h"
#include "bstune/version.h"
#include "journal_csv.h"
#include "json_config.h"

namespace bstune {

namespace {

// The history's columns before the free variables (and after them: the row's check).
constexpr const char* kHistoryColumns[] = {
    "evaluation", "phase",       "elapsed_s",    "cost",       "tracking",  "effort",
    "noise",      "saturation",  "tracking_raw", "effort_raw", "noise_raw", "diverged",
    "feasible",   "best_so_far", "chatter",      "chatter_raw"};
constexpr size_t kHistoryFixed = std::size(kHistoryColumns);
constexpr std::string_view kHistoryMark = "# bstune tune history: ";

std::string FingerprintLine(const TuneFingerprint& f) {
  return std::string(kHistoryMark) + "bstune " + f.version + ", job " + io::Hex16(f.job) +
         ", scenario " + io::Hex16(f.scenario) + ", files " + io::Hex16(f.files) + "\n";
}

std::string ColumnsLine(const std::vector<std::string>& free_names) {
  std::string o;
  for (const char* c : kHistoryColumns) o += (o.empty() ? "" : ",") + std::string(c);
  for (const std::string& n : free_names) o += "," + n;
  return o + ",check\n";
}

// The first two lines against this job's: a mismatch names the line and what differs.
void CheckHistoryHead(std::string_view text, const std::string& path, const TuneFingerprint& f,
                      const std::vector<std::string>& free_names) {
  const size_t eol = text.find('\n');
  const std::string_view first = text.substr(0, eol);
  auto fail = [&](int line, const std::string& what) {
    throw ConfigError(path + ":" + std::to_string(line), "",
                      what + "; run without --resume to start afresh");
  };
  if (first.substr(0, kHistoryMark.size()) != kHistoryMark) {
    fail(1, "not a bstune tuning history (its first line is not \"" +
                std::string(kHistoryMark.substr(0, kHistoryMark.size() - 2)) + "\")");
  }
  const std::string expected = FingerprintLine(f);
  const std::string_view want = std::string_view(expected).substr(0, expected.size() - 1);
  if (first != want) {
    // Which part: the fields in order, "bstune V", "job H", "scenario H", "files H".
    static constexpr const char* kWhat[] = {
        "written by another bstune version",
        "the job differs (another job, or this one changed: "
        "its patch, variables, set, seeds, cost or algorithm)",
        "the scenario differs (the job's scenario file changed)",
        "a file the scenario or the job reads (a model, a vehicle) changed"};
    std::string_view a = first.substr(kHistoryMark.size()), b = want.substr(kHistoryMark.size());
    for (int part = 0; part < 4; ++part) {
      const size_t ca = a.find(", "), cb = b.find(", ");
      if (a.substr(0, ca) != b.substr(0, cb)) {
        fail(1, std::string(kWhat[part]) + " (history: \"" + std::string(a.substr(0, ca)) +
                    "\", this job: \"" + std::string(b.substr(0, cb)) + "\")");
      }
      if (ca == std::string_view::npos || cb == std::string_view::npos) break;
      a.remove_prefix(ca + 2);
      b.remove_prefix(cb + 2);
    }
    fail(1, "the fingerprint line differs from this job's (\"" + std::string(want) + "\")");
  }
  const std::string columns = ColumnsLine(free_names);
  const std::string_view rest = eol == std::string_view::npos ? "" : text.substr(eol + 1);
  if (rest.substr(0, rest.find('\n')) != std::string_view(columns).substr(0, columns.size() - 1)) {
    fail(2, "the columns differ from this job's (" + columns.substr(0, columns.size() - 1) + ")");
  }
}

}  // namespace

uint64_t TuneFingerprint::salt() const { return Fnv1a(FingerprintLine(*this)); }

std::string TuneHistoryHeader(const std::vector<std::string>& free_names,
                              const TuneFingerprint& fingerprint) {
  return FingerprintLine(fingerprint) + ColumnsLine(free_names);
}

std::string TuneHistoryLine(const TuneHistoryRow& r, const std::vector<std::string>& free_names,
                            uint64_t salt) {
  std::string o = std::to_string(r.evaluation) + "," + r.phase;
  for (double v : {r.elapsed_s, r.cost.total, r.cost.tracking, r.cost.effort, r.cost.noise,
                   r.cost.saturation, r.cost.tracking_raw, r.cost.effort_raw, r.cost.noise_raw}) {
    o += "," + RoundTripNumber(v);
  }
  o += "," + std::to_string(r.cost.diverged) + "," + (r.cost.feasible ? "1" : "0") + "," +
       (r.best_so_far ? "1" : "0");
  for (double v : {r.cost.chatter, r.cost.chatter_raw}) o += "," + RoundTripNumber(v);
  for (const std::string& n : free_names) o += "," + RoundTripNumber(GetGain(r.spec, n));
  return io::WithRowCheck(std::move(o), salt);
}

std::string TuneHistoryCsv(const TuneSummary& s, const TuneFingerprint& fingerprint) {
  std::string o = TuneHistoryHeader(s.free_names, fingerprint);
  const uint64_t salt = fingerprint.salt();
  for (const TuneHistoryRow& r : s.history) o += TuneHistoryLine(r, s.free_names, salt);
  return o;
}

std::vector<TuneHistoryRecord> ReadTuneHistory(const std::string& path,
                                               const std::vector<std::string>& free_names,
                                               const TuneFingerprint& fingerprint) {
  return ParseTuneHistory(io::ReadInputFile(path, kMaxHistoryBytes), path, free_names, fingerprint);
}

std::vector<TuneHistoryRecord> ParseTuneHistory(const std::string& text, const std::string& path,
                                                const std::vector<std::string>& free_names,
                                                const TuneFingerprint& fingerprint) {
  CheckHistoryHead(text, path, fingerprint, free_names);
  const std::string header = TuneHistoryHeader(free_names, fingerprint);
  const uint64_t salt = fingerprint.salt();
  const size_t cells = kHistoryFixed + free_names.size() + 1;
  auto column_name = [&](size_t c) {
    return c < kHistoryFixed ? std::string(kHistoryColumns[c])
           : c + 1 < cells   ? free_names[c - kHistoryFixed]
                             : std::string("check");
  };
  std::vector<TuneHistoryRecord> records;
  io::ForEachJournalLine(
      text, path, header, "not the history of this job", [&](int line_no, std::string_view line) {
        const io::JournalRow row(path + ":" + std::to_string(line_no), line, cells, column_name,
                                 salt);
        TuneHistoryRecord rec;
        rec.evaluation = static_cast<int>(row.Integer(0, 1, std::numeric_limits<int>::max()));
        rec.phase = std::string(row.cell(1));
        rec.elapsed_s = row.Number(2);
        rec.cost.total = row.RequiredNumber(3);
        double* terms[] = {&rec.cost.tracking,   &rec.cost.effort,       &rec.cost.noise,
                           &rec.cost.saturation, &rec.cost.tracking_raw, &rec.cost.effort_raw,
                           &rec.cost.noise_raw};
        for (size_t k = 0; k < std::size(terms); ++k) *terms[k] = row.Number(4 + k);
        rec.cost.diverged = static_cast<int>(row.Integer(11, 0, std::numeric_limits<int>::max()));
        rec.cost.feasible = row.Integer(12, 0, 1) == 1;
        rec.best_so_far = row.Integer(13, 0, 1) == 1;
        rec.cost.chatter = row.Number(14);
        rec.cost.chatter_raw = row.Number(15);
        for (size_t k = 0; k < free_names.size(); ++k) {
          rec.values.push_back(row.RequiredNumber(kHistoryFixed + k));
        }
        rec.line = std::string(line) + "\n";
        rec.line_number = line_no;
        records.push_back(std::move(rec));
      });
  return records;
}

}  // namespace bstune
